# Experience replay (safecrl/continual/replay.py): reservoir of past samples, mixed into minibatches.
_target_: safecrl.continual.replay.ExperienceReplay
capacity: 5000000
replay_fraction: 0.5    # share of replayed samples in each actor minibatch
seed: ${seed}
critic_targets: ${conventions.replay.critic_targets}   # the critics also regress on replayed stored targets
draw: ${conventions.replay.draw}   # per_minibatch | per_epoch (one epoch-sized draw, reshuffled per pass)
insert: ${conventions.replay.insert}   # after_update | during_collection (an epoch replays its own samples)
stored_obs: ${conventions.replay.stored_obs}   # raw (normalised when replayed) | normalized (as collected)
stored_advantage: ${conventions.replay.stored_advantage}   # epoch (as the actor saw it) | episode_end (the released standardisation)
# CLEAR's behaviour cloning on the replayed samples (algo=clear sets both; 0 and false: the paper's replay)
policy_cloning: 0.0     # weight of KL(behaviour || current policy) on replayed states (CLEAR: 0.01)
value_cloning: false    # the critics regress on replayed states toward their values at collection
