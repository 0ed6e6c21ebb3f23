"""Pure-pursuit path follower (FMU ``PurePursuit``), with the ports of ``PathController``."""
