"""Plain PI velocity loops (FMU ``PIMotorControl``), with the ports of ``MotorControl``."""
