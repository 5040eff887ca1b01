"""skill_library package (to come)."""
