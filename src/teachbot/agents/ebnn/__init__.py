"""EBNN and λ-return Q-learning with episode replay (seed 002, Thrun 1994)."""
