"""Robotic Grasper using Raspberry Pi: an end-to-end grasping Q-network with an "I don't know" output (see ``agent``)."""
