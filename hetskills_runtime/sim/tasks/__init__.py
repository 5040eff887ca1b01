"""Tasks: one module per task, each a batched environment over a simulation backend."""
