"""EBNN and λ-return Q-learning with episode replay (Lifelong Learning Perspective, Thrun 1994)."""
