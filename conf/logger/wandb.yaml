# TensorBoard plus Weights & Biases (safecrl/run_log.py): the same scalars as updates.csv,
# episode returns/costs, evaluation means and task-boundary markers.
wandb:
  project: safecrl
  entity: null
  group: null
  tags: []
  mode: null     # online | offline | disabled; null: online where an account is configured
                 # (WANDB_API_KEY or a wandb login), else offline (no network needed)
