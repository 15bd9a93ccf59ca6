"""Mobile-robot navigation to a visual marker (Lifelong Learning Perspective, Thrun §IV): the ``nav-marker`` env."""
