# Damaged Ant Velocity (safecrl/envs/damaged_mujoco.py). Tasks: nominal, back, front.
name: ant
id: safecrl/DamagedAntVelocity-v0
task_kwarg: damage
max_episode_steps: 1000
velocity_threshold: 2.6222  # cost 1 per step when the planar speed exceeds it
cost_limit: 25               # per episode; the safety mechanisms' default (the paper's)
nominal_task: nominal           # the undamaged task: switches into it are repairs in metrics.json
