"""Studies over many runs: parameter sweeps and Monte Carlo (sweeping), gain tuning with optuna (tuning)."""
