"""Studies of many runs: sweeps, tuning, sensitivities and the chunk runner they share."""
