"""Layer 2, the simulators: the kinematic model, the MuJoCo crawler (dm_control), their
batches, the Gymnasium env, and `SIMULATORS` (`rlsnac.sims.registry`)."""
