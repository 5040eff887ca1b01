"""Importers: source motion files -> MotionClip on the SMPL skeleton."""
