"""The Raspberry Pi grasper arm (Robotic Grasper using Raspberry Pi): steppers/PWM servos on GPIO, the grasper loop, its grid world."""
