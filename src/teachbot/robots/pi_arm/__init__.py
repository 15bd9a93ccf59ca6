"""The Raspberry Pi grasper arm of seed 003: steppers/PWM servos on GPIO, the grasper loop, its grid world."""
