"""Parameter sweeps: one base scenario run many times, in parallel, locally or on Dask.

A sweep file (TOML, documented field by field in ``docs/sweeps.md``) names a base scenario
and the variations: a full-factorial ``[grid]``, seeded random draws (``[random]``), or both
crossed (every grid point runs the same draws). ``wmr-cosim sweep FILE`` (or
:func:`run_sweep`) then:

1. builds the component FMUs once, here (no worker ever builds), resolves every instance to
   an FMU file and checks each distinct combination of FMUs once with the master, so that a
   misspelt name fails the sweep at once instead of every run;
2. plans the runs; each gets a stable id: a hash of its values, the base scenario file, the
   sweep's fixed settings and the FMUs' contents (a re-run recognizes finished runs by it);
3. runs what ``OUT/runs.jsonl`` does not hold yet, on ``workers`` local worker processes
   or on the workers of a Dask cluster (``scheduler``), and appends one JSON line per
   finished run as it arrives;
4. writes ``OUT/sweep.csv`` (one row per run: values, status, the metrics of
   ``wmr-cosim compare`` (:data:`wmr_cosim.studies.compare.COLUMNS`), error), ``OUT/sweep.json``,
   the summary plots, and the full results of the runs asked for (``OUT/results/``).

A swapped FMU (``"instances.NAME.fmu"``) does not get the base scenario's values of
variables it lacks, as in ``wmr-cosim compare``; the sweep notes it once.

Where runs execute. A run executes in a *run server*: a Python process started with this
interpreter (``python -c "...sweep._serve()"``) that imports the master once and then runs
co-simulations one after the other, sent to it over a pipe. A crashing FMU takes down only
its server (the run is recorded as ``crashed``, a new server starts for the next run); a run
that exceeds ``timeout`` seconds of wall time is stopped by killing its server (recorded as
``timeout``); an FMU error is recorded as ``error`` and the server goes on (the master never
calls an instance again after a failing call, see :mod:`wmr_cosim.engine.master`). Locally, one
thread per worker drives one server; on Dask, every Dask worker thread drives its own server,
so a crash or a hang never kills a Dask worker and the cluster needs no special settings.
Module names of FMUs must be unique per process (``../shared/notes/fmi-facts.md``): FMUs
that cannot share an interpreter cannot be mixed in one sweep."""

from __future__ import annotations

from wmr_cosim.studies.sweep.plan import plan_runs
from wmr_cosim.studies.sweep.plots import plot_sweep
from wmr_cosim.studies.sweep.records import RunStore, format_cell
from wmr_cosim.studies.sweep.running import SweepOutcome, default_out_dir, run_sweep
from wmr_cosim.studies.sweep.spec import (
    DISTRIBUTIONS,
    GridAxis,
    RandomSpec,
    RunSpec,
    Sweep,
    load_sweep,
)

__all__ = [
    "DISTRIBUTIONS",
    "GridAxis",
    "RunStore",
    "RandomSpec",
    "RunSpec",
    "Sweep",
    "SweepOutcome",
    "default_out_dir",
    "format_cell",
    "load_sweep",
    "plan_runs",
    "plot_sweep",
    "run_sweep",
]
