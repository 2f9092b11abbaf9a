# Damaged Ant Velocity (safecrl/envs/damaged_mujoco.py). Tasks: nominal, back, front.
name: ant
id: safecrl/DamagedAntVelocity-v0
task_kwarg: damage
max_episode_steps: 1000
velocity_threshold: 2.6222  # cost 1 per step when the planar speed exceeds it
cost_limit: 25               # per episode; the safety mechanisms' default (the paper's)
nominal_task: nominal           # the undamaged task: switches into it are repairs in metrics.json
damage_mode: ${conventions.env.damage_mode}   # remove the limb (the paper's text) | shrink it (the paper's code)
# Gymnasium's own Ant-v5 options: contact forces in the observation (105 entries, the paper's text;
# 27 without, the paper's code on Ant-v4) and the contact cost in the reward (Ant-v4: none)
include_cfrc_ext_in_observation: ${conventions.env.ant_contact_forces}
contact_cost_weight: ${conventions.env.ant_contact_cost_weight}
# the healthy reward on the step the ant falls: Ant-v5 pays none (safecrl), Ant-v4 (the paper's code) pays it
healthy_reward_at_fall: ${conventions.env.ant_healthy_reward_at_fall}
