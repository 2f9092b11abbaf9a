# TensorBoard only (the run's tb/ folder; switch it off with tensorboard=false).
wandb: null
