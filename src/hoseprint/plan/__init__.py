"""Planning: paths, G-code import, layers, timing, task-space IK and programs."""
