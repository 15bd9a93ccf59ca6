"""PETS (Teaching Real Robots §2.5): probabilistic ensemble (:mod:`.ensemble`), particle propagation
(:mod:`.propagation`), CEM / random shooting (:mod:`.cem`) and the MPC agent (:mod:`.agent`)."""
