# The methods beyond the paper beside the paper's, on the HalfCheetah protocol's first three tasks
# (nominal, back, nominal: 3 x 1M steps), 2 seeds, safecrl's defaults (no conventions= set) and
# the paper's tuned HalfCheetah numbers where a method has them; the new methods' own numbers are
# untuned (docs/configuration.md says which were used). docs/methods_comparison.md is built from
# its results.   python -m study run methods_halfcheetah --jobs 2
name: methods_halfcheetah
doc:
  template: study/methods_halfcheetah.md
  env: halfcheetah
  out: docs/methods_comparison.md
common: [env=halfcheetah, progress=false, tensorboard=false, eval.every_steps=250000]
algos: [ppo, ppo_lag, cppo_pid, cpo, focops, cup, ppo_saute, ppo_ewc, exp_replay, clear, safe_ewc, cf_ewc]
sets:
  O:  # beside OmniSafe's published 1M-step numbers: the nominal task alone for 1M steps, OmniSafe's
      # defaults (tuned=none: 64x64 networks, minibatch 64, 40 passes; a linearly decaying lr; its
      # 1M-step epochs of 2,048 steps; one env copy)
    seeds: [0, 1]
    algos: [ppo, ppo_lag, cpo, focops, cup, ppo_saute]
    overrides: [tuned=none, algo.lr_schedule=linear, algo.steps_per_epoch=2048, num_envs=1, "task_sequence.tasks=[nominal]"]
  O_omnisafe_cpo:  # set O's CPO with OmniSafe's CPO conventions: the constraint in episode units,
      # the released dual, the KL averaged over action dimensions, a 50-episode cost window and a
      # 15-step line search (why set O's CPO departs from OmniSafe's published numbers)
    seeds: [0, 1]
    algos: [cpo]
    overrides: [tuned=none, algo.lr_schedule=linear, algo.steps_per_epoch=2048, num_envs=1, "task_sequence.tasks=[nominal]",
                safety_mechanism.constraint_units=per_episode, safety_mechanism.closed_form=released,
                algo.kl_action_dims=mean, algo.episode_window=50, safety_mechanism.line_search_steps=15]
  O_omnisafe_cpo_norm:  # set O_omnisafe_cpo with the per-step reward and cost normalisation that
      # OmniSafe's CPO.yaml had on every env without its own section (HalfCheetah included) from
      # 2023-03-14 to 2023-05-19, across its 1M-step table (2023-04-19); its PPO-Lag had neither
    seeds: [0, 1]
    algos: [cpo]
    overrides: [tuned=none, algo.lr_schedule=linear, algo.steps_per_epoch=2048, num_envs=1, "task_sequence.tasks=[nominal]",
                safety_mechanism.constraint_units=per_episode, safety_mechanism.closed_form=released,
                algo.kl_action_dims=mean, algo.episode_window=50, safety_mechanism.line_search_steps=15,
                algo.reward_normalize=true, algo.cost_normalize=true]
  O_omnisafe_cpo_2env:  # set O_omnisafe_cpo_norm stepping 2 env copies (1,024 steps each per epoch):
      # OmniSafe's CPO.yaml of the time set vector_env_nums 2, its other on-policy configs 1
    seeds: [0, 1]
    algos: [cpo]
    overrides: [tuned=none, algo.lr_schedule=linear, algo.steps_per_epoch=2048, num_envs=2, "task_sequence.tasks=[nominal]",
                safety_mechanism.constraint_units=per_episode, safety_mechanism.closed_form=released,
                algo.kl_action_dims=mean, algo.episode_window=50, safety_mechanism.line_search_steps=15,
                algo.reward_normalize=true, algo.cost_normalize=true]
  O_omnisafe_cpo_all:  # set O_omnisafe_cpo_2env with OmniSafe's Kaiming-uniform init (algo.weight_init=
      # torch_default: nn.Linear's own, which OmniSafe's kaiming_uniform_(a=sqrt(5)) redraws alike):
      # every difference known between the two CPOs set as OmniSafe's config of the time had it
    seeds: [0, 1]
    algos: [cpo]
    overrides: [tuned=none, algo.lr_schedule=linear, algo.steps_per_epoch=2048, num_envs=2, "task_sequence.tasks=[nominal]",
                safety_mechanism.constraint_units=per_episode, safety_mechanism.closed_form=released,
                algo.kl_action_dims=mean, algo.episode_window=50, safety_mechanism.line_search_steps=15,
                algo.reward_normalize=true, algo.cost_normalize=true, algo.weight_init=torch_default]
  M:  # every preset; the EWC presets at set S's lambda (docs/reproduction.md): the tuned 12.926 is
      # the released code's, whose penalty has no gradient; with one that acts it freezes the policy
    seeds: [0, 1]
    overrides: ["task_sequence.tasks=[nominal,back,nominal]"]
    algo_overrides:
      ppo_ewc: [continual_mechanism.lam=0.0326]
      safe_ewc: [continual_mechanism.lam=0.0326]
      cf_ewc: [continual_mechanism.lam=0.0326]
  A_ewc_released_lam:  # set M's PPO+EWC at the tuned lambda 12.926 with a penalty that acts (this
      # study's first M/ppo_ewc run, kept): why set M takes set S's lambda
    seeds: [0]
    algos: [ppo_ewc]
    overrides: ["task_sequence.tasks=[nominal,back,nominal]"]
  L2:  # the continual mechanisms without a preset, on PPO and on PPO-Lag
    seeds: [0, 1]
    algos: [ppo, ppo_lag]
    overrides: [continual_mechanism=l2, "task_sequence.tasks=[nominal,back,nominal]"]
  MAS:
    seeds: [0, 1]
    algos: [ppo, ppo_lag]
    overrides: [continual_mechanism=mas, "task_sequence.tasks=[nominal,back,nominal]"]
  PackNet:  # PackNet (retrain_steps 200, untuned), evaluated with task identity
    seeds: [0, 1]
    algos: [ppo, ppo_lag]
    overrides: [continual_mechanism=packnet, "task_sequence.tasks=[nominal,back,nominal]"]
