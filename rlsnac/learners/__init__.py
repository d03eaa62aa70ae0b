"""Layer 3, the learners: the `Learner` protocol, RLS-NAC, SGA, the robust RLS-NAC,
Q-learning, Stable-Baselines3, and `LEARNERS` (`rlsnac.learners.registry`)."""
