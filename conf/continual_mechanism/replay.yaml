# Experience replay (safecrl/continual/replay.py): reservoir of past samples, mixed into minibatches.
_target_: safecrl.continual.replay.ExperienceReplay
capacity: 5000000
replay_fraction: 0.5    # share of replayed samples in each actor minibatch
seed: ${seed}
