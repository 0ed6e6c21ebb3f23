"""Former home of the master; it lives in :mod:`wmr_cosim.engine` now (kept for old imports)."""

from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec

__all__ = ["CoSimulation", "Connection", "InstanceSpec"]
