"""Embedded deployment of the grasper Q-network (Robotic Grasper using Raspberry Pi; numpy only; see ``qpolicy`` and ``export``).

Nothing here imports torch: ``qpolicy.py`` is a single self-contained file (numpy only, no teachbot
imports) that can be copied to a Raspberry Pi together with the exported ``.npz`` weights.
"""
