"""Tables and figures from any set of runs: ``python -m safecrl.report RUN_OR_SWEEP_DIR... --out DIR``."""
