"""Skill programs: models, YAML loader with located errors, Python builder, validation."""
