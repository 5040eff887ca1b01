import os

# Offscreen rendering through Mesa's EGL; must be set before the first `import mujoco`.
os.environ.setdefault("MUJOCO_GL", "egl")
