"""Mobile-robot navigation to a visual marker (seed 002, Thrun §IV): the ``nav-marker`` env."""
