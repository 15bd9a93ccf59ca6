"""Human-in-the-loop transfer learning for collision avoidance (the Human-in-the-loop Transfer Learning paper): annotation, 4-30-4
pre-training, weight transfer to 12 time-delayed inputs, online learning from U(a)."""
