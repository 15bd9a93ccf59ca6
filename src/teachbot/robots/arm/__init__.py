"""The simulated and real OpenMANIPULATOR-X: MJCF model, kinematics, dynamics, limits, sim/REST drivers, fake server, IK."""
