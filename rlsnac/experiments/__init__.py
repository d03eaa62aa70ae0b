"""Layer 5, experiments: Fig. 1, the comparison, sweeps, the ablation, plots, videos, the
speed table and the best achievable velocity (`limit/`)."""
