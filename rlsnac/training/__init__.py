"""Layer 4, training: the run config, the trainer and its compiled kinematic loop, run
directories and checkpoints, the process pool and Ray."""
