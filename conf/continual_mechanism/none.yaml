# No continual mechanism (safecrl/continual/none.py): plain fine-tuning across tasks.
_target_: safecrl.continual.none.NoContinual
