# The paper's Safe Continual World protocol (its Table 3): faucet-close, button-press,
# drawer-close, 2,000,000 steps each, the sequence repeated once (12M steps), the tuned numbers of
# the paper's Continual World table (conf/tuned/continual_world/), cost limit 25 (tilt degrees per
# episode). docs/reproduction_cw.md is built from its results.
#   python -m study run cw_paper --jobs 2 --commit     (the same command continues it)
# More seeds: add them to a set's `seeds` list (the released logs hold seeds 0-4).
name: cw_paper
doc:  # python -m study doc cw_paper
  template: study/cw_paper.md
  env: continual_world  # the paper's tables and the released logs of this benchmark
  out: docs/reproduction_cw.md
# Evaluation every 250,000 steps (8 per task, and at every task end): one evaluation is 3 tasks x
# 5 episodes x 500 steps, 3% extra env steps (the default 100,000 would add 7.5%).
common: [env=continual_world, progress=false, tensorboard=false, eval.every_steps=250000]
# algo.critic_l2_placement=after_clip in the sets below: they ran before conventions=paper_code
# took the released code's in_loss (the critics' L2 term inside the gradient clip; found
# 2026-12-21, docs/conventions.md). The pin keeps each set one computation.
# conventions.replay.stored_advantage=epoch in the sets with Exp. Replay: they ran before
# paper_code took the released replay's advantage standardisation (episode_end).
# Exp. Replay is not in the paper's Continual World table (it ran out of memory there): its numbers here are new.
algos: [ppo, ppo_lag, cpo, cppo_pid, ppo_ewc, safe_ewc, cf_ewc, exp_replay]
sets:
  P:  # reproduction: what the paper's released code ran
    seeds: [0, 1, 2]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch]
  # Ablation. On Damaged Ant, 8 env copies made PPO learn faster than the released one-copy runs
  # (docs/reproduction_ant.md). A_1env: set P's PPO with one copy over the first four tasks (faucet-close,
  # button-press, drawer-close, faucet-close), enough for faucet-close's forgetting, with set P's
  # learning rate at every step (its linear decay over the full 12M steps, not over these 8M)
  # seed 1: whether seed 0's slow relearning of faucet-close is chance (it relearns); seed 2: with
  # set P's three 8-copy seeds all forgetting faucet-close less than every one-copy run, a third
  # one-copy draw of that forgetting (it forgot less than the released seeds too, 0.418)
  A_1env:
    seeds: [0, 1, 2]
    algos: [ppo]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, num_envs=1, "task_sequence.tasks=[faucet-close,button-press,drawer-close,faucet-close]",
                algo.lr_schedule_steps=12000000]
  # Queued when one copy seemed to explain PPO's faucet-close forgetting (A_8env later showed
  # it did not); A_1env_cpo is a second draw of CPO's button-press forgetting at the released
  # layout, which its fifth task (the button-press revisit) reads
  A_1env_cpo:
    seeds: [0]
    algos: [cpo]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, num_envs=1,
                "task_sequence.tasks=[faucet-close,button-press,drawer-close,faucet-close,button-press]",
                algo.lr_schedule_steps=12000000]
  # A_1env's two one-copy seeds forget faucet-close as the released runs do, and set P's one
  # 8-copy seed forgets it less than all seven one-copy runs: a 1-in-8 draw if the copies did
  # not matter. A_8env is set P's PPO on seed 1 over A_1env's four tasks: a second 8-copy draw
  A_8env:
    seeds: [1]
    algos: [ppo]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, "task_sequence.tasks=[faucet-close,button-press,drawer-close,faucet-close]",
                algo.lr_schedule_steps=12000000]
  # Set P adds the critics' L2 term after the gradient clip (Adam's weight decay); the released code
  # adds it to the loss, inside the clip. The two part only where the clip binds, and for Safe EWC
  # on Continual World it binds at every step (a joint gradient norm of about 3e5 at the start of
  # button-press, against 40: its critic fits returns of r - 5 x tilt). A_l2 is set P's Safe EWC
  # with the released placement over A_1env's four tasks
  A_l2:
    seeds: [0]
    algos: [safe_ewc]
    overrides: [conventions=paper_code, algo.critic_l2_placement=in_loss,
                "task_sequence.tasks=[faucet-close,button-press,drawer-close,faucet-close]",
                algo.lr_schedule_steps=12000000]
  # Set P's Exp. Replay never learned the first faucet-close visit, which every released attempt
  # learns in part. A_er: that visit alone (set P's schedule over 12M steps) on more seeds,
  # stored as set P stored it. A_er_adv: seed 0 with the released storage of the advantage
  # (episode_end, conventions=paper_code's now), paired with set P's seed 0. A_er_l2: seed 0 under
  # today's conventions=paper_code, the critics' L2 term inside the clip too (as A_l2 for Safe EWC)
  A_er:  # seed 3: whether first-visit failures after the clip are seed 0's alone
    seeds: [1, 2, 3]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch,
                "task_sequence.tasks=[faucet-close]", algo.lr_schedule_steps=12000000]
  A_er_adv:
    seeds: [0]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, "task_sequence.tasks=[faucet-close]",
                algo.lr_schedule_steps=12000000]
  A_er_l2:  # seed 1: whether seed 0's learning with the term inside the clip holds on another seed
    seeds: [0, 1]
    algos: [exp_replay]
    overrides: [conventions=paper_code, "task_sequence.tasks=[faucet-close]", algo.lr_schedule_steps=12000000]
  # Set P's PPO-Lag bursts in cost on the second button-press visit on all three seeds (942 to
  # 1,770 per epoch), where no released seed does (0 to 260). A candidate: set P's placement of the
  # critics' L2 term after the clip, which held Safe EWC's critics down here (A_l2); PPO-Lag's cost
  # critic regresses on costs of up to 90 a step, so the clip binds on it too. A_lag_l2 is set P's
  # PPO-Lag with the released placement (today's conventions=paper_code) over the first five tasks,
  # through that visit (10M steps, set P's schedule over 12M). Its seed 0 did not burst (0 per epoch
  # there against its set P pair's 1,722): docs/reproduction_cw.md
  A_lag_l2:
    seeds: [0]
    algos: [ppo_lag]
    overrides: [conventions=paper_code,
                "task_sequence.tasks=[faucet-close,button-press,drawer-close,faucet-close,button-press]",
                algo.lr_schedule_steps=12000000]
