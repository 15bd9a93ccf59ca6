"""The simulated OpenMANIPULATOR-X: MJCF model, kinematics, dynamics perturbation, reach envs (seed 001)."""
