"""Task documents: the versioned JSON, its validation, templates, goals and scoring, and the
compiler from a task to a MuJoCo scene (`mujoco.MjSpec`)."""
