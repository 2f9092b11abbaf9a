# Default sequence of env=halfcheetah: the paper's.
defaults:
  - damaged_mujoco
