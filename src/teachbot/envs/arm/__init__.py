"""Reach tasks on the OpenMANIPULATOR-X (seed 001): arm-reach, arm-reach-real, the batched ArmReachVec."""
