# PackNet (safecrl/continual/packnet.py): each task visit gets an equal share of the actor's weights,
# pruned by magnitude and frozen after it; with task identity, evaluation acts on a finished task
# with the weights it had.
_target_: safecrl.continual.packnet.PackNet
retrain_steps: 200      # Adam steps on the kept weights after each prune, toward the unpruned policy
