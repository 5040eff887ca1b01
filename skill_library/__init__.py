"""Skill encoders (one module per family), the skill registry and shipped checkpoints."""
