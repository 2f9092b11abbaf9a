# safecrl's own conventions: every convention switch's default, in one place. Each module's
# config reads its switch from here (e.g. conf/algo/ppo.yaml: obs_clip: ${conventions.algo.obs_clip}),
# so a value is written once; conventions=paper_code (which starts from this file) switches them
# to what the paper's released code did. docs/conventions.md says what each key changes and why.
# A conventions file of your own starts from this one too: `defaults: [safecrl, _self_]`.
algo:                              # both bases (conf/algo/ppo.yaml, trpo.yaml)
  action_clip: true                # actions clipped to the bounds before env.step
  lr_schedule: constant            # the actor's lr
  obs_clip: 5.0                    # the normalised observation, clipped to +-5
  episode_window: 100              # finished episodes averaged for the mechanisms' statistics ...
  episode_window_scope: task       # ... restarted at each task switch ...
  episode_stats: window            # ... the window's mean at the update
  weight_init: orthogonal          # the networks' initial weights
  grad_clip: per_network           # max_grad_norm applied to each network's gradient apart
  critic_l2_placement: after_clip  # critic_l2 as Adam's weight decay, after the clip
  kl_action_dims: sum              # TRPO/CPO: the KL summed over action dims, averaged over states
  timeout_bootstrap: normalized    # the critics' input at a time-out: the normalised final observation
cpo:                               # conf/safety_mechanism/cpo.yaml
  constraint_units: per_step       # c in the per-step cost's unit
  closed_form: safecrl             # the dual's closed form (checked against a brute-force solution)
  line_search_start: ${oc.select:safety_mechanism.step_fraction,null}  # the search starts at the tuned step fraction ...
  line_search_decay: 0.8           # ... and shrinks by 0.8 ...
  line_search_steps: 20            # ... at most 20 times
pid_lagrangian:                    # conf/safety_mechanism/pid_lagrangian.yaml
  penalty_max: 100.0               # the multiplier's clamp
  integral_init: 0.0               # the PID's integral start
reward_shaping:                    # conf/safety_mechanism/reward_shaping.yaml
  loss_term: surrogate             # location=loss: beta * cost advantage in the surrogate
ewc:                               # conf/continual_mechanism/ewc.yaml, online_ewc.yaml, cf_ewc.yaml
  penalty_gradient: true           # the penalty's gradient reaches the actor
  memory: per_visit                # a Fisher slot per visit: a revisit adds one
cf_ewc:                            # conf/continual_mechanism/cf_ewc.yaml
  cost_scale: ${oc.select:tuned.cf_cost_scale,null}  # step costs scaled before 1 / (1 + c): the tuned scale
replay:                            # conf/continual_mechanism/replay.yaml
  critic_targets: false            # the critics fit this epoch's data only
  draw: per_minibatch              # a fresh reservoir draw per minibatch
  insert: after_update             # samples enter the reservoir after the update
  stored_obs: raw                  # observations stored raw, normalised when replayed
  stored_advantage: epoch          # the advantage the actor maximised, standardised over its epoch
env:                               # conf/env/halfcheetah.yaml, ant.yaml
  damage_mode: remove              # a damaged limb's geoms and joints removed
  ant_contact_forces: true         # Ant-v5: the 105-entry observation with contact forces
  ant_contact_cost_weight: 5.0e-4  # Ant-v5's contact cost
  ant_healthy_reward_at_fall: false  # Ant-v5: the falling step pays no healthy reward
