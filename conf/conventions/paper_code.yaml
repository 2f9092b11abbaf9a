# What the paper's released code (MACS-Research-Lab/safe-crl, built on SafePO) did, wherever it
# departs from safecrl's defaults (conventions/safecrl.yaml, which this file starts from). Each
# module reads its own values from here, so this file composes with every algo, env and
# mechanism; a single key on the command line still wins (e.g. conventions=paper_code
# continual_mechanism.penalty_gradient=true).
# docs/conventions.md says what each key changes and why safecrl's default differs.
defaults:
  - safecrl
  - _self_
algo:
  action_clip: false               # the raw Gaussian sample goes to env.step
  lr_schedule: linear              # actor lr to 0 over the whole run (torch LinearLR)
  obs_clip: null                   # Gymnasium's NormalizeObservation: no clip
  episode_window: 20               # the 20-episode running mean (deque(maxlen=20)) ...
  episode_window_scope: run        # ... never reset at a task switch ...
  episode_stats: epoch_running_mean  # ... averaged over the epoch's episode ends (logger.get_stats)
  weight_init: torch_default       # nn.Linear's own init (kaiming_uniform, a=sqrt(5))
  grad_clip: joint                 # clip_grad_norm_(policy.parameters(), 40): all networks at once
  critic_l2_placement: in_loss     # loss += 0.001 * sum(w^2) over the critics, before that clip
  kl_action_dims: mean             # TRPO/CPO: KL averaged over states and action dims
  timeout_bootstrap: raw_obs       # Gymnasium's final_observation, never normalised, fed to the critics
cpo:
  constraint_units: per_episode    # c = EpCost - limit
  closed_form: released            # the dual as transcribed in SafePO's cpo.py
  line_search_start: 1.0           # the search starts at the full step ...
  line_search_decay: ${oc.select:safety_mechanism.step_fraction,null}  # ... shrinking by the tuned "step fraction"
  line_search_steps: 15
pid_lagrangian:
  penalty_max: null                # sum_norm=True: no clamp
  integral_init: 0.001             # lagrangian_multiplier_init, passed as the PID's integral start
reward_shaping:
  loss_term: released_constant     # location=loss: - beta * mean episode cost, a constant (no gradient)
ewc:
  penalty_gradient: false          # anchors cloned without detach(): the penalty's gradient is 0
  memory: per_task                 # Fisher slots keyed by task: a revisit overwrites
cf_ewc:
  cost_scale: null                 # raw step costs in 1 / (1 + c)
replay:
  critic_targets: true             # critics also fit the replayed stored targets
  draw: per_epoch                  # one epoch-sized draw, reused (reshuffled) over all passes
  insert: during_collection        # samples enter the reservoir as episodes finish
  stored_obs: normalized           # observations stored as normalised when collected
  stored_advantage: episode_end    # standardised at each episode's end over the epoch buffer then
env:
  damage_mode: shrink              # geoms (and HalfCheetah's masses) x 1e-4, joints kept
  ant_contact_forces: false        # Ant-v4 default: 27-entry observation
  ant_contact_cost_weight: 0.0     # Ant-v4 default: no contact cost in the reward
  ant_healthy_reward_at_fall: true  # Ant-v4: the falling step still pays the healthy reward
