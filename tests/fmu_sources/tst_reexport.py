"""Test FMU whose script only re-exports its slave class, as generated entry points do.

pythonfmu 0.7.0 drops a reference to such a module's __dict__ on every instantiation; without
the master's guard the second instantiation in a process fails and the process later crashes.
"""

from tstimpl_reexport import TstReexport

__all__ = ["TstReexport"]
