"""Former home of :class:`Result`; it lives in :mod:`wmr_cosim.engine.results` now."""

from wmr_cosim.engine.results import Result

__all__ = ["Result"]
