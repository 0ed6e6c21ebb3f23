"""Current-limiting amplifier between the motor control and the plant (see README.md)."""
