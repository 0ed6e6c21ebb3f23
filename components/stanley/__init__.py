"""Stanley path follower (FMU ``Stanley``), with the ports of ``PathController``."""
