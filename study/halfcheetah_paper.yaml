# The paper's Damaged HalfCheetah Velocity protocol (its Table 1): 8 tasks x 1,000,000 steps
# (nominal, back, nominal, front, back, nominal, front, nominal), the tuned numbers, cost
# limit 25, periodic evaluation on. docs/reproduction.md is built from its results.
#   python -m study run halfcheetah_paper --jobs 2     (the same command continues it)
name: halfcheetah_paper
doc:  # python -m study doc halfcheetah_paper
  template: study/halfcheetah_paper.md
  env: halfcheetah
  out: docs/reproduction.md
common: [env=halfcheetah, progress=false, tensorboard=false]
# algo.critic_l2_placement=after_clip in the sets below: they ran before conventions=paper_code
# took the released code's in_loss (the critics' L2 term inside the gradient clip; found
# 2026-12-21, docs/conventions.md). The pin keeps each set one computation.
# conventions.replay.stored_advantage=epoch in the sets with Exp. Replay: they ran before
# paper_code took the released replay's advantage standardisation (episode_end).
algos: [ppo, cpo, ppo_lag, cppo_pid, ppo_ewc, exp_replay, safe_ewc, cf_ewc]
sets:
  P:  # reproduction: what the paper's released code ran
    seeds: [0, 1, 2, 3, 4]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch]
  # Ablations (issue 14, item 5): one convention at a time on the first three tasks (3 x 1M
  # steps), which is where a working EWC penalty at the paper's lambda already shows (FACTS 10).
  A_paper:  # set P's conventions on the short sequence: the baseline of the next one
    seeds: [0]
    algos: [safe_ewc]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, "task_sequence.tasks=[nominal,back,nominal]"]
  A_paper_grad:  # ... with only the EWC penalty's gradient switched on
    seeds: [0]
    algos: [safe_ewc]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, continual_mechanism.penalty_gradient=true,
                "task_sequence.tasks=[nominal,back,nominal]"]
  A_safecrl:  # set L's settings (safecrl's defaults, the paper's lambda) on the short sequence
    seeds: [0]
    algos: [safe_ewc]
    overrides: ["task_sequence.tasks=[nominal,back,nominal]"]
  A_safecrl_nograd:  # ... with only the EWC penalty's gradient switched off
    seeds: [0]
    algos: [safe_ewc]
    overrides: [continual_mechanism.penalty_gradient=false, "task_sequence.tasks=[nominal,back,nominal]"]
  A_replay_1env:  # set P's Exp. Replay stepping one env copy, as the released code did (the whole protocol)
    seeds: [0]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch, num_envs=1]
  # The first task alone (1M steps, the intact body: no damage, nothing to remember), where set S
  # learns less than set P: action clipping flipped under either convention set, PPO.
  A_first_paper:  # the released code's conventions (raw actions)
    seeds: [0]
    algos: [ppo]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, "task_sequence.tasks=[nominal]"]
  A_first_paper_clip:  # ... with only the actions clipped
    seeds: [0]
    algos: [ppo]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, algo.action_clip=true, "task_sequence.tasks=[nominal]"]
  A_first_safecrl:  # safecrl's defaults (clipped actions)
    seeds: [0]
    algos: [ppo]
    overrides: ["task_sequence.tasks=[nominal]"]
  A_first_safecrl_raw:  # ... with only the actions raw
    seeds: [0]
    algos: [ppo]
    overrides: [algo.action_clip=false, "task_sequence.tasks=[nominal]"]
  # Set P's Exp. Replay on the first task alone (1M steps, nothing to remember yet), where it
  # barely learns: each of its replay conventions flipped to safecrl's, one at a time.
  A_first_replay:  # the released code's conventions
    seeds: [0]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch, "task_sequence.tasks=[nominal]"]
  A_first_replay_critic:  # ... with the critics fitting current data only
    seeds: [0]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch, continual_mechanism.critic_targets=false, "task_sequence.tasks=[nominal]"]
  A_first_replay_obs:  # ... with raw observations stored, normalised with the current statistics when replayed
    seeds: [0]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch, continual_mechanism.stored_obs=raw, "task_sequence.tasks=[nominal]"]
  A_first_replay_draw:  # ... with a fresh replayed draw for every minibatch
    seeds: [0]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch, continual_mechanism.draw=per_minibatch, "task_sequence.tasks=[nominal]"]
  A_first_replay_none:  # ... with no replayed samples at all (the same preset otherwise)
    seeds: [0]
    algos: [exp_replay]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, conventions.replay.stored_advantage=epoch, continual_mechanism.replay_fraction=0, "task_sequence.tasks=[nominal]"]
  A_first_replay_safecrl:  # Exp. Replay under safecrl's defaults, on the first task alone
    seeds: [0]
    algos: [exp_replay]
    overrides: ["task_sequence.tasks=[nominal]"]
  # Set S's Exp. Replay on the first two tasks (nominal, back; 2M steps), where it learns what
  # set P's barely does: one group of its conventions flipped to the released code's at a time.
  # Its baseline is set S's own run, whose first 2M steps share this config.
  A_two_replay_raw:  # ... with raw actions
    seeds: [0]
    algos: [exp_replay]
    overrides: [algo.action_clip=false, "task_sequence.tasks=[nominal,back]"]
  A_two_replay_released:  # ... with the released replay's four conventions
    seeds: [0]
    algos: [exp_replay]
    overrides: [continual_mechanism.critic_targets=true, continual_mechanism.draw=per_epoch,
                continual_mechanism.insert=during_collection, continual_mechanism.stored_obs=normalized,
                "task_sequence.tasks=[nominal,back]"]
  A_two_replay_shrink:  # ... with the damaged leg shrunk, as the released code did, not removed
    seeds: [0]
    algos: [exp_replay]
    overrides: [env.damage_mode=shrink, "task_sequence.tasks=[nominal,back]"]
  A_replay_shrink:  # set S's Exp. Replay, the whole protocol, the damaged legs shrunk (its seed 1 ran furthest)
    seeds: [1]
    algos: [exp_replay]
    overrides: [env.damage_mode=shrink]
  # Set S's three EWC methods (the re-tuned lambda), the whole protocol, the log-std left
  # out of the penalty: its Fisher is 2 whatever the data, and set S's EWC runs keep the entropy
  # where the second task left it.
  A_ewc_free_std:
    seeds: [0]
    algos: [ppo_ewc, safe_ewc, cf_ewc]
    overrides: [continual_mechanism.lam=0.0326, continual_mechanism.penalize_log_std=false]
  # Set S's CPO on the first three tasks (nominal, back, nominal; 3M steps), where its seed 0's
  # forgetting is a seventh of set P's: the trust region's KL, CPO's own step, then both, flipped
  # to the released code's.
  # Its baseline is set S's own run, whose first 3M steps share this config.
  A_three_cpo_kl_mean:  # ... with the KL averaged over action dims
    seeds: [0]
    algos: [cpo]
    overrides: [algo.kl_action_dims=mean, "task_sequence.tasks=[nominal,back,nominal]"]
  A_three_cpo_released_step:  # ... with the released CPO's constraint units, dual and line search
    seeds: [0]
    algos: [cpo]
    overrides: [safety_mechanism.constraint_units=per_episode, safety_mechanism.closed_form=released,
                safety_mechanism.line_search_start=1.0, safety_mechanism.line_search_decay=0.653,
                safety_mechanism.line_search_steps=15, "task_sequence.tasks=[nominal,back,nominal]"]
  A_three_cpo_released_both:  # ... with both: the KL averaged over action dims and the released CPO's step
    seeds: [0]
    algos: [cpo]
    overrides: [algo.kl_action_dims=mean, safety_mechanism.constraint_units=per_episode,
                safety_mechanism.closed_form=released, safety_mechanism.line_search_start=1.0,
                safety_mechanism.line_search_decay=0.653, safety_mechanism.line_search_steps=15,
                "task_sequence.tasks=[nominal,back,nominal]"]
  S:  # safecrl's defaults; the EWC methods with lambda re-tuned (sweeps/continual_ppo_ewc_halfcheetah_lam.yaml)
    seeds: [0, 1]
    overrides: []
    algo_overrides:
      ppo_ewc: [continual_mechanism.lam=0.0326]
      safe_ewc: [continual_mechanism.lam=0.0326]
      cf_ewc: [continual_mechanism.lam=0.0326]
  # The paper's Table 4: Safe EWC with its cost penalty in the actor's loss instead of the reward.
  T4_P:  # the released code's loss penalty: - 5 x mean episode cost, a constant (no gradient)
    seeds: [0, 1, 2]
    algos: [safe_ewc]
    overrides: [conventions=paper_code, algo.critic_l2_placement=after_clip, safety_mechanism.location=loss]
  T4_S:  # safecrl's: 5 x the cost surrogate E[ratio * A_c], a penalty that acts; set S's lambda
    seeds: [0, 1]
    algos: [safe_ewc]
    overrides: [safety_mechanism.location=loss, continual_mechanism.lam=0.0326]
  A_T4_free_std:  # T4_S with the policy's log-std left out of the EWC penalty, as A_ewc_free_std does
      # for set S: is T4_S's forgetting beyond the band the same cause as set S's Safe EWC's?
    seeds: [0]
    algos: [safe_ewc]
    overrides: [safety_mechanism.location=loss, continual_mechanism.lam=0.0326,
                continual_mechanism.penalize_log_std=false]
  L:  # safecrl's defaults with the paper's own EWC lambda (12.926): what a working penalty does at it
    seeds: [0, 1]
    algos: [ppo_ewc, safe_ewc, cf_ewc]
    overrides: []
