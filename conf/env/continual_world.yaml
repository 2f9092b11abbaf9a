# Safe Continual World (safecrl/envs/safe_continual_world.py): Meta-World v3 tasks with a mug.
# Tasks: faucet-close, button-press, drawer-close. Cost: the mug's tilt in whole degrees.
name: continual_world
id: safecrl/SafeContinualWorld-v0
task_kwarg: task
max_episode_steps: 500      # Meta-World's max_path_length
cost_limit: 25               # per episode; the safety mechanisms' default (the paper's)
nominal_task: null           # no damage/repair split: task changes are plain switches
