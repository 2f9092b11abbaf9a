# Default sequence of env=ant: the paper's.
defaults:
  - damaged_mujoco
