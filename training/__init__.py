"""training package (to come)."""
