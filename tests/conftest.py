import os

# MuJoCo's offscreen renderer on a machine without a screen or GPU.
os.environ.setdefault("MUJOCO_GL", "egl")
