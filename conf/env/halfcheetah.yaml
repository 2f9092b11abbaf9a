# Damaged HalfCheetah Velocity (safecrl/envs/damaged_mujoco.py). Tasks: nominal, back, front.
name: halfcheetah
id: safecrl/DamagedHalfCheetahVelocity-v0
task_kwarg: damage          # the gymnasium.make argument a task name is passed as
max_episode_steps: 1000
velocity_threshold: 3.2096  # cost 1 per step when the x-velocity exceeds it
cost_limit: 25               # per episode; the safety mechanisms' default (the paper's)
nominal_task: nominal           # the undamaged task: switches into it are repairs in metrics.json
damage_mode: ${conventions.env.damage_mode}   # remove the limb (the paper's text) | shrink it (the paper's code)
