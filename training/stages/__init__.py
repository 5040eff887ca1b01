"""The paper's training stages, one module each: config tree, what to build, and the entry point."""
