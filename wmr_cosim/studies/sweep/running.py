"""Running a sweep: the runs still to do, on a backend, as their records arrive."""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmr_cosim.engine import output_folder
from wmr_cosim.errors import WmrCosimError

if TYPE_CHECKING:
    pass
from wmr_cosim.studies.sweep.backends import DaskBackend, LocalBackend
from wmr_cosim.studies.sweep.plan import plan_runs
from wmr_cosim.studies.sweep.plots import plot_sweep
from wmr_cosim.studies.sweep.records import RunStore, one_line, write_table
from wmr_cosim.studies.sweep.spec import STATUSES, RunSpec, Sweep, load_sweep, log


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did.

    ``records`` maps run number -> the run's record (``status``, ``metrics``, ``error``, ...)
    for every run of the plan that has one; ``counts`` status -> number of runs;
    ``skipped`` the runs found done in ``runs.jsonl``; ``files`` what was written.
    """

    out_dir: Path
    runs: list[RunSpec]
    records: dict[int, dict[str, Any]]
    counts: dict[str, int]
    skipped: int
    wall_time: float
    table: Path
    files: list[Path] = field(default_factory=list)

    @property
    def failed(self) -> int:
        """Runs that did not end ok."""
        return sum(n for status, n in self.counts.items() if status != "ok")


def default_out_dir(sweep: Sweep) -> Path:
    """``results/sweeps/<name>`` (relative to the current folder, as ``wmr-cosim run``).

    Args:
        sweep: the sweep (its ``name``).
    """
    return Path("results") / "sweeps" / sweep.name


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _result_file(out_dir: Path, run: RunSpec) -> Path:
    return out_dir / "results" / f"{run.index:04d}_{run.run_id}.csv"


def run_sweep(
    sweep: Sweep | str | Path,
    out_dir: str | Path | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    timeout: float | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    plots: bool | None = None,
    fmu_logging: str = "warning",
    build: bool = True,
    echo: Callable[[str], None] | None = None,
) -> SweepOutcome:
    """Run a sweep, or what is left of it, and write its table, plots and kept results.

    Args:
        sweep: a :class:`Sweep` or the path of a sweep file.
        out_dir: output folder (None: ``results/sweeps/<name>``). A folder that holds a
            ``runs.jsonl`` of an earlier (interrupted) call goes on from there.
        workers: local worker processes (None: one per core); not with ``scheduler``.
        scheduler: address of a Dask distributed scheduler (``tcp://host:8786``); the runs
            become tasks of that cluster.
        timeout: wall-time limit of one run [s] (None: the sweep file's ``timeout``, if any).
        retry_failed: run again the runs recorded as failed (error, timeout, crashed).
        progress: show a progress bar on stderr.
        plots: draw the summary plots (None: the sweep file's ``output.plots``).
        fmu_logging: FMU log messages that reach the workers' logs (as ``wmr-cosim run``).
        build: build stale component FMUs first (here, once).
        echo: callable for the few lines of information (None: silent).

    Returns:
        A :class:`SweepOutcome`.

    Raises:
        ScenarioError: a bad sweep file, or runs whose FMUs and names do not fit.
        WmrCosimError: the workers could not be started or reached.
        KeyboardInterrupt: after an interrupt; the finished runs are kept (and the table
            written), the same call goes on from there.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if workers is not None and scheduler is not None:
        raise WmrCosimError("--workers is for local runs; with --scheduler the cluster decides")
    if workers is not None and workers < 1:
        raise WmrCosimError(f"--workers must be >= 1, got {workers}")
    timeout = sweep.timeout if timeout is None else timeout
    if timeout is not None and not timeout > 0:
        raise WmrCosimError(f"--timeout must be a positive number of seconds, got {timeout!r}")
    say = echo or (lambda text: None)
    out = output_folder.prepare(
        Path(out_dir) if out_dir is not None else default_out_dir(sweep), "--out"
    )
    # one sweep per folder at a time: two would run every run twice and mix their records
    with output_folder.FolderLock(out, "wmr-cosim sweep"):
        return _sweep_into(
            sweep,
            out,
            build,
            retry_failed,
            scheduler,
            workers,
            timeout,
            say,
            fmu_logging,
            progress,
            plots,
        )


def _sweep_into(
    sweep: Sweep,
    out: Path,
    build: bool,
    retry_failed: bool,
    scheduler: str | None,
    workers: int | None,
    timeout: float | None,
    say: Callable[[str], None],
    fmu_logging: str,
    progress: bool,
    plots: bool | None,
) -> SweepOutcome:
    """The body of :func:`run_sweep`, with ``out`` made, absolute and locked."""
    started = time.monotonic()

    runs = plan_runs(sweep, build=build)
    store = RunStore(out / "runs.jsonl")
    if store.bad_lines:
        log.warning("%s: %d unreadable line(s) ignored", store.path, store.bad_lines)
    keeper = _Keeper(sweep, runs, store, out)

    def done(run: RunSpec) -> bool:
        record = store.records.get(run.run_id)
        if record is None or (retry_failed and record["status"] != "ok"):
            return False
        # a run whose results are wanted but not on disk (the list changed): run again
        return not (keeper.listed(run) and record["status"] == "ok" and not keeper.has_csv(run))

    todo = [r for r in runs if not done(r)]
    skipped = len(runs) - len(todo)
    notes = list(dict.fromkeys(note for run in runs for note in run.notes))
    for note in notes:
        say(f"note: {note}")
    backend = None
    try:
        if todo:
            backend = _make_backend(scheduler, workers, out, timeout, runs, todo)
            say(
                f"sweep {sweep.name}: {len(runs)} runs, {skipped} done before, {len(todo)} to "
                f"run on {backend.describe()}"
            )
            _execute_runs(sweep, todo, keeper, backend, store, fmu_logging, progress)
        else:
            say(f"sweep {sweep.name}: all {len(runs)} runs done before")
        # worst runs that finished in an earlier call, when their data was not kept
        extra = keeper.missing()
        if extra:
            backend = backend or _make_backend(scheduler, workers, out, timeout, runs, extra)
            say(f"running {len(extra)} of the worst runs again for their full results")
            _execute_runs(sweep, extra, keeper, backend, store, fmu_logging, progress)
        keeper.prune()
    except BaseException:
        if backend is not None:
            backend.close(abort=True)
        raise
    finally:
        table = out / "sweep.csv"
        write_table(sweep, runs, store, table)
        store.close()
    if backend is not None:
        backend.close()

    records = {r.index: store.records[r.run_id] for r in runs if r.run_id in store.records}
    counts = {s: 0 for s in STATUSES}
    for record in records.values():
        counts[record["status"]] = counts.get(record["status"], 0) + 1
    outcome = SweepOutcome(
        out_dir=out,
        runs=runs,
        records=records,
        counts=counts,
        skipped=skipped,
        wall_time=time.monotonic() - started,
        table=table,
        files=[table],
    )
    summary = out / "sweep.json"
    info = {**_summary(sweep, outcome, scheduler, workers), "notes": notes}
    summary.write_text(json.dumps(info, indent=2) + "\n")
    outcome.files.append(summary)
    outcome.files += sorted(keeper.files())
    if plots if plots is not None else sweep.plots:
        outcome.files += plot_sweep(sweep, runs, records, out)
    return outcome


def _make_backend(
    scheduler: str | None,
    workers: int | None,
    out: Path,
    timeout: float | None,
    runs: Sequence[RunSpec],
    todo: Sequence[RunSpec],
):
    """The Dask backend (FMUs of all ``runs`` shipped), or local workers, no more than needed."""
    if scheduler is not None:
        return DaskBackend(scheduler, timeout, runs)
    n = min(workers or _default_workers(), sum(1 for r in todo if r.scenario is not None) or 1)
    return LocalBackend(n, out / "logs", timeout)


class _Keeper:
    """Which runs' full results go to ``OUT/results/``: those of ``keep_results`` and the
    ``keep_worst`` ones (largest metric among the ok runs; NaN, e.g. never settled, counts as
    worst). While the sweep runs, every worker returns its data when ``keep_worst`` is set and
    the current worst are written as they come; :meth:`prune` removes the files of runs that
    were overtaken, so no run has to be repeated for its results."""

    def __init__(self, sweep: Sweep, runs: Sequence[RunSpec], store: RunStore, out: Path):
        self.sweep = sweep
        self.runs = {r.run_id: r for r in runs}
        self.store = store
        self.out = out
        self.keep = set(sweep.keep_results)
        self._worst: list[tuple[float, str]] = []  # (badness, run id), worst first
        for run_id in self.runs:
            record = store.records.get(run_id)
            if record is not None:
                self._rank(run_id, record)

    def _rank(self, run_id: str, record: dict[str, Any]) -> bool:
        """Enter a finished run in the worst list; True if it is among the worst now."""
        if self.sweep.keep_worst is None:
            return False
        count, metric = self.sweep.keep_worst
        self._worst = [item for item in self._worst if item[1] != run_id]  # a run done again
        if record["status"] != "ok":
            return False
        value = record.get("metrics", {}).get(metric)
        badness = math.inf if value is None or math.isnan(value) else value
        if len(self._worst) == count and badness <= self._worst[-1][0]:
            return False
        self._worst.append((badness, run_id))
        self._worst.sort(key=lambda item: item[0], reverse=True)
        del self._worst[count:]
        return True

    def listed(self, run: RunSpec) -> bool:
        """In ``keep_results``."""
        return run.index in self.keep

    def wants_data(self, run: RunSpec) -> bool:
        """Whether the worker should send the run's full results back."""
        return self.listed(run) or self.sweep.keep_worst is not None

    def has_csv(self, run: RunSpec) -> bool:
        """A results file of this run is on disk."""
        record = self.store.records.get(run.run_id) or {}
        return bool(record.get("csv")) and (self.out / record["csv"]).is_file()

    def save(self, run: RunSpec, record: dict[str, Any], data: Any) -> None:
        """Rank a finished run and write its results if they are wanted (``record["csv"]``)."""
        among_worst = self._rank(run.run_id, record)
        if data is None or not (self.listed(run) or among_worst):
            return
        from wmr_cosim.engine.results import Result

        path = _result_file(self.out, run)
        path.parent.mkdir(parents=True, exist_ok=True)
        Result(data).to_csv(path)
        record["csv"] = str(path.relative_to(self.out))

    def missing(self) -> list[RunSpec]:
        """Worst runs without a results file (finished in an earlier call)."""
        return [self.runs[i] for _, i in self._worst if not self.has_csv(self.runs[i])]

    def prune(self) -> None:
        """Remove the results files of runs neither listed nor among the worst any more."""
        wanted = {run_id for _, run_id in self._worst}
        for run_id, run in self.runs.items():
            record = self.store.records.get(run_id)
            if record and record.get("csv") and not self.listed(run) and run_id not in wanted:
                (self.out / record["csv"]).unlink(missing_ok=True)
                self.store.add({**record, "csv": None})

    def files(self) -> list[Path]:
        """The results files kept."""
        return [self.out / r["csv"] for r in self.store.records.values() if r.get("csv")]


def _execute_runs(
    sweep: Sweep,
    runs: Sequence[RunSpec],
    keeper: _Keeper,
    backend: Any,
    store: RunStore,
    fmu_logging: str,
    progress: bool,
) -> None:
    """Send runs to the backend, record each as it finishes, show the progress."""
    from tqdm import tqdm

    counts = {"ok": 0, "failed": 0}
    bar = tqdm(total=len(runs), unit="run", desc=sweep.name, disable=not progress, leave=True)

    def finish(run: RunSpec, reply: dict[str, Any]) -> None:
        record = {
            "run": run.index,
            "run_id": run.run_id,
            "sample": run.sample,
            "status": reply["status"],
            "values": run.values,
            "metrics": reply.get("metrics") or {},
            "t_end": reply.get("t_end"),
            "t_fail": reply.get("t_fail"),
            "wall_time": reply.get("wall_time"),
            "error": one_line(reply.get("error")),
            "worker": reply.get("worker"),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "csv": None,
        }
        keeper.save(run, record, reply.get("data"))
        store.add(record)
        counts["ok" if record["status"] == "ok" else "failed"] += 1
        bar.set_postfix(counts, refresh=False)
        bar.update(1)

    try:
        futures = {}
        for run in runs:
            if run.scenario is None:  # the values themselves were refused: nothing to run
                finish(run, {"status": "error", "error": run.error, "wall_time": 0.0})
                continue
            task = {
                "index": run.index,
                "run_id": run.run_id,
                "scenario": run.scenario,
                "fmus": {name: str(path) for name, path in run.fmus.items()},
                "roles": sweep.roles,
                "keep": keeper.wants_data(run),
                "fmu_logging": fmu_logging,
            }
            futures[backend.submit(task)] = run
        for future in backend.as_completed(list(futures)):
            run = futures.pop(future)  # dropped at once: a Dask cluster frees the result
            reply = backend.outcome(future)
            if reply is not None:
                finish(run, reply)
    finally:
        bar.close()


def _summary(
    sweep: Sweep, outcome: SweepOutcome, scheduler: str | None, workers: int | None
) -> dict[str, Any]:
    from wmr_cosim.studies.compare import COLUMNS as METRICS

    units = {m: METRICS[m][0] for m in sweep.metrics}
    units.update({"t_end": "s", "wall_time": "s"})
    return {
        "sweep": str(sweep.path),
        "base": str(sweep.base_path),
        "name": sweep.name,
        "mode": sweep.mode,
        "samples": sweep.samples,
        "seed": sweep.seed,
        "runs": len(outcome.runs),
        "counts": outcome.counts,
        "skipped_as_done": outcome.skipped,
        "wall_time_s": outcome.wall_time,
        "executor": f"dask {scheduler}" if scheduler else f"local ({workers or 'one per core'})",
        "varied": sweep.keys,
        "units": units,
    }
