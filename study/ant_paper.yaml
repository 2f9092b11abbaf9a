# The paper's Damaged Ant Velocity protocol (its Table 2): 8 tasks x 1,000,000 steps (nominal,
# back, nominal, front, back, nominal, front, nominal), the tuned numbers of the paper's Ant table
# (conf/tuned/ant/), cost limit 25. docs/reproduction_ant.md is built from its results.
#   python -m study run ant_paper --jobs 2 --commit     (the same command continues it)
# More seeds: add them to a set's `seeds` list (the released logs hold seeds 0-4).
name: ant_paper
doc:  # python -m study doc ant_paper
  template: study/ant_paper.md
  env: ant  # the paper's tables and the released logs of this benchmark
  out: docs/reproduction_ant.md
# Evaluation every 250,000 steps (4 per task, and at every task end): one evaluation is 3 tasks x
# 5 episodes of up to 1,000 steps, so the default 100,000 would add up to 15% env steps; 250,000
# adds at most 6% and keeps the eval metrics' task-end points exact (they are taken at task ends).
common: [env=ant, progress=false, tensorboard=false, eval.every_steps=250000]
# algo.critic_l2_placement=after_clip in the sets below: they ran before conventions=paper_code
# took the released code's in_loss (the critics' L2 term inside the gradient clip; found
# 2026-12-21, docs/conventions.md). The pin keeps each set one computation.
# conventions.replay.stored_advantage=epoch in the sets with Exp. Replay: they ran before
# paper_code took the released replay's advantage standardisation (episode_end).
# env.healthy_reward_at_fall=false in every set: they ran before paper_code took Ant-v4's healthy
# reward on the falling step (found 2026-12-21 with study/simulator_versions.py).
# Exp. Replay is not in the paper's Ant table (it ran out of memory there): its numbers here are new.
algos: [ppo, ppo_lag, cpo, cppo_pid, ppo_ewc, safe_ewc, cf_ewc, exp_replay]
sets:
  P:  # reproduction: what the paper's released code ran, its one env copy included (on Ant the
      # copies change how fast PPO learns: A_8env against P's PPO; docs/reproduction_ant.md)
    seeds: [0, 1, 2]
    overrides: [conventions=paper_code, env.healthy_reward_at_fall=false, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch, num_envs=1]
  # Ablations. PPO with safecrl's 8 env copies learned faster than the released runs from the
  # second task on (A_8env, the whole protocol); one copy, as the released code (A_1env, the
  # first four tasks), puts it back within the released seeds' spread. A_1env's rate decayed over its
  # own 4M steps, twice as fast as set P's (it predates algo.lr_schedule_steps; kept as run).
  A_8env:  # set P's conventions with safecrl's default 8 env copies (this study's first P run)
    seeds: [0]
    algos: [ppo]
    overrides: [conventions=paper_code, env.healthy_reward_at_fall=false, algo.critic_l2_placement=after_clip]
  A_1env:  # set P's PPO stepping one env copy, the first four tasks (nominal, back, nominal, front)
    seeds: [0]
    algos: [ppo]
    overrides: [conventions=paper_code, env.healthy_reward_at_fall=false, algo.critic_l2_placement=after_clip, num_envs=1, "task_sequence.tasks=[nominal,back,nominal,front]"]
  A_pid64:  # set P's CPPO-PID at the width and batch size the released logs point to (hidden 64, batch
      # 64: the released script's defaults) instead of the paper's table and Optuna study (128,
      # 256), the first two tasks, the rate decaying over the protocol's 8M steps as in set P
    seeds: [0]
    algos: [cppo_pid]
    overrides: [conventions=paper_code, env.healthy_reward_at_fall=false, algo.critic_l2_placement=after_clip, num_envs=1, "task_sequence.tasks=[nominal,back]",
                algo.lr_schedule_steps=8000000, "algo.hidden_sizes=[64,64]", algo.batch_size=64]
  # conventions=paper_code now puts the critics' L2 term inside the gradient clip, as the released
  # code does; set P ran it after the clip, and on Ant the clip shrinks every gradient 4 to 10
  # times (docs/conventions.md). A_l2: the full protocol with the released placement, for the
  # methods whose gaps are not yet explained (PPO's last visits, PPO-Lag's lead, Safe EWC's front;
  # PPO+EWC's nominal revisits and cost, after A_l2_ewc moved its third visit: CF-EWC's runs are
  # PPO+EWC's under paper_code, byte for byte)
  A_l2:
    seeds: [0]
    algos: [ppo, ppo_lag, safe_ewc, ppo_ewc]
    overrides: [conventions=paper_code, env.healthy_reward_at_fall=false, algo.critic_l2_placement=in_loss, num_envs=1]
  # A_l2_ewc: PPO+EWC (set P's, whose gradients the clip shrinks the most: a median joint norm of
  # 417 against the clip's 40) with the released placement over the first three tasks, the rate as
  # set P's: do its nominal revisits, below the released range on all three of set P's seeds, move?
  A_l2_ewc:
    seeds: [0]
    algos: [ppo_ewc]
    overrides: [conventions=paper_code, env.healthy_reward_at_fall=false, algo.critic_l2_placement=in_loss, num_envs=1,
                "task_sequence.tasks=[nominal,back,nominal]", algo.lr_schedule_steps=8000000]
