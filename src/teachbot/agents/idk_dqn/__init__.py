"""Seed 003: an end-to-end grasping Q-network with an "I don't know" output (see ``agent``)."""
