"""Stage 2 of the paper: the text-to-motion skill (frozen text encoder, text-conditioned policy)."""
