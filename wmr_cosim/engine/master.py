"""The co-simulation master: runs FMI 2.0 and 3.0 FMUs connected output -> input.

Co-simulation FMUs step themselves; model-exchange FMUs are integrated between communication
points by :mod:`wmr_cosim.engine.model_exchange`; both look alike to the algorithms.

It knows nothing about the models it runs. :meth:`CoSimulation.check` plans the run
(:mod:`wmr_cosim.engine.plan`: model descriptions, parameters, connections, sources,
recording, time grid, execution order) without loading anything. :meth:`CoSimulation.run`
extracts each FMU into one temporary folder (always removed; unsafe archives are refused),
instantiates all, calls ``fmi2SetupExperiment(t0)`` (FMI 3.0: the start time goes with
``fmi3EnterInitializationMode``; no stop time: the FMU's own ``t + h`` may
land a rounding error past it), sets start values of variables with ``initial="approx"``,
enters initialization mode, sets the other parameters and start values, exits it; then reads
every instance's outputs and, in execution order, sets each instance's inputs and reads its
outputs again. That state is the first recorded row. The macro steps are the algorithm's
(:mod:`wmr_cosim.engine.algorithms`).

Status handling: ``fmi2Warning`` is logged and the run goes on. ``fmi2Discard`` from
``fmi2DoStep`` with ``fmi2Terminated`` true is the FMU's request to end the simulation (FMI 2.0
section 4.2.3; Reference-FMUs' Stair does it, and a pythonfmu slave whose ``do_step`` returns
False): a fixed-step run ends normally at the FMU's ``fmi2LastSuccessfulTime``
(:mod:`wmr_cosim.engine.algorithms` says where the last row is), with every row up to it, and
:attr:`CoSimulation.termination` (and ``result.termination``) says so. Any other
``fmi2Discard`` from ``fmi2DoStep`` stops a fixed-step run with :class:`FMUError` (there is no
retry with a smaller step). ``fmi2Error`` and ``fmi2Fatal`` stop the run with
:class:`FMUError` naming the instance, the time, the call and the FMU's last log messages;
that instance is never called again (a pythonfmu instance crashes the process on a call after
a fatal status), the others are terminated and freed. A NaN or infinite value is never
passed to an FMU input. After any failure the rows recorded so far are on the exception as
``err.result`` and in ``output_csv``.
"""

from __future__ import annotations

import ctypes
import logging
import math
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wmr_cosim.engine import interrupts, module_clash
from wmr_cosim.engine.algorithms import (
    Algorithm,
    RunContext,
    algorithm_named,
    exchange,
)
from wmr_cosim.engine.archive import ArchiveError, safe_extract
from wmr_cosim.engine.extraction_paths import check_host_path, extraction_folder
from wmr_cosim.engine.instance import (
    Instance,
    format_time,
    guard_pythonfmu_module,
)
from wmr_cosim.engine.instances import make_instance
from wmr_cosim.engine.model_description import is_pythonfmu, unused_at_run_time
from wmr_cosim.engine.options import FIXED_STEP_ALGORITHMS, FMU_LOGGING
from wmr_cosim.engine.plan import (
    Connection,
    InstanceSpec,
    Plan,
    SourceFn,
    check_time_grid,
    make_plan,
)
from wmr_cosim.engine.results import Recorder, Result, ResultsWriteError, RowWriter
from wmr_cosim.errors import FMULoadError, SetupError, WmrCosimError

__all__ = [
    "FMU_LOGGING",
    "CoSimulation",
    "Connection",
    "InstanceSpec",
    "Termination",
    "guard_pythonfmu_module",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Termination:
    """An FMU asked to end the run (fmi2Discard from fmi2DoStep with fmi2Terminated true).

    Attributes:
        instance: the instance that asked.
        requested_time: its ``fmi2LastSuccessfulTime`` [s], where it stopped.
        end_time: time of the run's last recorded row [s] (``requested_time`` unless that
            fell inside a communication step of several instances).
    """

    instance: str
    requested_time: float
    end_time: float

    def __str__(self) -> str:
        text = (
            f"instance '{self.instance}' asked to end the simulation at "
            f"t={format_time(self.requested_time)}"
        )
        if not math.isclose(self.end_time, self.requested_time, rel_tol=1e-9, abs_tol=1e-12):
            text += (
                f"; that is inside a communication step, so the run ends at the last common "
                f"point t={format_time(self.end_time)}"
            )
        return text


class CoSimulation:
    """A co-simulation of FMI 2.0 co-simulation FMUs; see the module docstring for the rules.

    Use as a context manager (or call :meth:`close`) so extracted FMUs are removed even if a
    run is interrupted; :meth:`run` removes its own extraction folder in any case.
    """

    def __init__(
        self,
        instances: Sequence[InstanceSpec],
        connections: Sequence[Connection],
        *,
        sources: Mapping[str, SourceFn] | None = None,
        start_time: float = 0.0,
        stop_time: float,
        base_step: float,
        algorithm: str | Algorithm = "gauss-seidel",
        record: Sequence[str] | None = None,
        record_interval: float | None = None,
        output_csv: str | Path | None = None,
        progress: bool = False,
        fmu_logging: str = "warning",
        real_time: float | None = None,
    ):
        """Describe a co-simulation; nothing is loaded until :meth:`check` or :meth:`run`.

        Args:
            instances: the FMU instances (:class:`InstanceSpec`), names unique.
            connections: output -> input couplings (:class:`Connection`); an input takes
                one feed.
            sources: ``"instance.input"`` -> callable ``t -> float``
                (:mod:`wmr_cosim.engine.sources`) for inputs not fed by a connection.
            start_time: t0 [s].
            stop_time: end of the run [s]; an integer number of ``base_step`` after t0.
            base_step: the base communication step h [s]; t_n = t0 + n h.
            algorithm: ``"gauss-seidel"``, ``"jacobi"`` (:mod:`wmr_cosim.engine.algorithms`)
                or an :class:`~wmr_cosim.engine.algorithms.Algorithm` object.
            record: ``"instance.variable"`` names to record (None: all outputs of all
                instances).
            record_interval: recording interval [s], an integer multiple of ``base_step``
                (None: every step).
            output_csv: CSV file that receives the rows as the run goes (None: none).
            progress: show a tqdm progress bar on stderr.
            fmu_logging: which FMU log messages reach the Python logger
                ``"wmr_cosim.fmu"``: ``"off"`` (FMU logging switched off entirely, so an
                FMUError cannot quote the FMU), ``"error"``, ``"warning"``, ``"info"`` or
                ``"debug"``.
            real_time: pace the run against the wall clock: this many simulated seconds per
                wall-clock second (1.0: real time; None: as fast as possible); a warning says
                when the run falls behind by more than 0.05 s, and by how much at most.
        """
        self.instances = list(instances)
        self.connections = list(connections)
        self.sources = dict(sources or {})
        self.start_time = start_time
        self.stop_time = stop_time
        self.base_step = base_step
        self.algorithm = algorithm
        self.record = None if record is None else list(record)
        self.record_interval = record_interval
        self.output_csv = None if output_csv is None else Path(output_csv)
        self.progress = progress
        self.fmu_logging = fmu_logging
        if real_time is not None and not (math.isfinite(real_time) and real_time > 0):
            raise SetupError(
                f"expected a positive factor (simulated s per wall-clock s), got {real_time!r}",
                field="real_time",
            )
        self.real_time = real_time
        self.termination: Termination | None = None  # set by run() when an FMU ended it
        self._tmpdirs: list[Path] = []

    # -- context management -----------------------------------------------------------------

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:
        # a copy sent to another process (isolation, Dask) owns no extraction folder here
        state = self.__dict__.copy()
        state["_tmpdirs"] = []
        return state

    def close(self) -> None:
        """Remove any extraction folder left behind (run() normally removes its own)."""
        while self._tmpdirs:
            shutil.rmtree(self._tmpdirs.pop(), ignore_errors=True)

    # -- validation --------------------------------------------------------------------------

    def check(self) -> None:
        """Validate everything without running; raises a :class:`WmrCosimError` subclass."""
        self._plan()

    def execution_order(self) -> list[str]:
        """Instance names in the order Gauss-Seidel steps them (:mod:`wmr_cosim.engine.graph`)."""
        return self._plan()[0].order

    def instance_kinds(self) -> dict[str, tuple[str, str]]:
        """Instance name -> (FMI version, interface), as the run would load it.

        Also for a system the run would refuse for an algebraic loop (``info`` lists it).
        """
        n_steps, record_every = check_time_grid(
            self.start_time, self.stop_time, self.base_step, self.record_interval
        )
        plan = make_plan(
            self.instances,
            self.connections,
            self.sources,
            self.record,
            n_steps,
            record_every,
            allow_loops=True,
        )
        return {ip.name: (str(ip.md.fmiVersion), ip.interface) for ip in plan.instances}

    def _algorithm(self) -> Algorithm:
        if isinstance(self.algorithm, Algorithm):
            return self.algorithm
        if self.algorithm not in FIXED_STEP_ALGORITHMS:
            raise SetupError(
                f"expected one of {', '.join(FIXED_STEP_ALGORITHMS)} or an Algorithm, got "
                f"{self.algorithm!r} (adaptive steps: wmr_cosim.engine.AdaptiveCoSimulation)",
                field="algorithm",
            )
        return algorithm_named(self.algorithm)

    def _plan(self) -> tuple[Plan, Algorithm]:
        n_steps, record_every = check_time_grid(
            self.start_time, self.stop_time, self.base_step, self.record_interval
        )
        algorithm = self._algorithm()
        if self.fmu_logging not in FMU_LOGGING:
            raise SetupError(
                f"expected one of {', '.join(FMU_LOGGING)}, got {self.fmu_logging!r}",
                field="fmu_logging",
            )
        plan = make_plan(
            self.instances,
            self.connections,
            self.sources,
            self.record,
            n_steps,
            record_every,
            allow_loops=algorithm.solves_loops,
        )
        algorithm.check(plan)
        return plan, algorithm

    def module_clashes(self) -> list[str]:
        """Why this co-simulation cannot run in this process (empty: it can).

        A pythonfmu FMU whose module this process already imported from different code would
        silently run that code (:mod:`wmr_cosim.engine.module_clash`); such a run belongs in
        a process of its own (:func:`wmr_cosim.engine.isolate.run_isolated`).
        """
        return [
            why
            for ip in self._plan()[0].instances
            for why in module_clash.clashes_in_process(ip.name, ip.spec.fmu, ip.modules)
        ]

    # -- running -----------------------------------------------------------------------------

    def run(self) -> Result:
        """Run the co-simulation and return the recorded :class:`Result`.

        On failure the raised :class:`WmrCosimError` carries the rows computed so far as
        ``err.result``, and ``output_csv`` (if given) holds them too.
        """
        plan, algorithm = self._plan()
        for ip in plan.instances:
            clashes = module_clash.clashes_in_process(ip.name, ip.spec.fmu, ip.modules)
            if clashes:
                raise module_clash.ModuleClashError(clashes[0], path=ip.spec.fmu)
        _warn_of_memory(plan, self.output_csv)
        self.termination = None
        columns = {"units": plan.record_units, "integer_names": plan.integer_names}
        recorder = Recorder(plan.record_names, plan.n_rows, **columns)
        tmp = Path(tempfile.mkdtemp(prefix="wmr_cosim_"))
        self._tmpdirs.append(tmp)
        slaves: list[Instance] = []
        writer: RowWriter | None = None
        try:
            with interrupts.deferred():  # never a KeyboardInterrupt inside an FMU's own code
                if any(is_pythonfmu(ip.md) for ip in plan.instances):
                    check_host_path(tmp.absolute())  # before any FMU is called: it would crash
                if self.output_csv is not None:
                    writer = RowWriter(self.output_csv, plan.record_names, **columns)
                self._instantiate(plan, tmp, slaves)  # fills slaves as it goes, for cleanup
                ctx = self._initialize(plan, slaves, recorder, writer, algorithm)
                algorithm.run(ctx)
                t_end = float(recorder.rows[recorder.count - 1, 0])  # earlier if an FMU ended it
                self.termination = _termination(slaves, t_end)
                errors = [e for e in (s.shutdown(t_end) for s in slaves) if e is not None]
                if errors:
                    raise errors[0]
        except BaseException as exc:
            self._abort(slaves, recorder, writer, exc)
            raise
        finally:
            for slave in slaves:
                slave.release_log()
            shutil.rmtree(tmp, ignore_errors=True)
            if tmp in self._tmpdirs:
                self._tmpdirs.remove(tmp)
        if writer is not None:
            try:
                writer.write(recorder.rows[writer.rows_written : recorder.count])
                writer.close()
            except ResultsWriteError as exc:  # the disk filled up at the very end
                path, rows = writer.salvage()
                if path is not None:
                    exc.append_detail(f"the {rows} complete rows written were kept in {path}")
                exc.result = recorder.result()
                raise
        result = recorder.result()
        result.termination = self.termination
        return result

    def _abort(
        self,
        slaves: list[Instance],
        recorder: Recorder,
        writer: RowWriter | None,
        exc: BaseException,
    ) -> None:
        """After a failure: release healthy instances, keep what was computed, and say where."""
        t = recorder.rows[recorder.count - 1, 0] if recorder.count else self.start_time
        for slave in slaves:
            try:
                error = slave.shutdown(float(t))
            except Exception as cleanup_exc:  # the first failure is the one reported
                error = cleanup_exc
            if error is not None and error is not exc:
                log.warning("while stopping after a failure: %s", error)
        count = recorder.count
        detail = None
        if writer is not None and writer.failed:  # the disk is full: keep what reached it
            path, rows = writer.salvage()
            if path is not None:
                detail = f"the {rows} complete rows written before were kept in {path}"
        elif writer is not None:
            try:
                if count:
                    writer.write(recorder.rows[writer.rows_written : count])
                    path = writer.close()
                    detail = (
                        f"the {count} rows computed up to "
                        f"t={format_time(recorder.rows[count - 1, 0])} were saved to {path}"
                    )
                else:
                    writer.discard()  # keep an older FILE rather than replace it by a header
            except ResultsWriteError as write_exc:
                log.error("could not save partial results: %s", write_exc)
                path, rows = writer.salvage()
                if path is not None:
                    detail = f"the {rows} complete rows written before were kept in {path}"
            except OSError as write_exc:
                log.error("could not save partial results: %s", write_exc)
        if isinstance(exc, WmrCosimError):
            exc.result = recorder.result()
            if detail:
                exc.append_detail(detail)
        elif detail:
            log.error("run stopped by %s; %s", type(exc).__name__, detail)

    def _duration(self) -> float:
        """stop_time - start_time [s] (a model-exchange instance's default max step is 1/50)."""
        return float(self.stop_time - self.start_time)

    def _instantiate(self, plan: Plan, tmp: Path, slaves: list[Instance]) -> None:
        unzipped: dict[Path, Path] = {}
        for k, ip in enumerate(plan.instances):
            path = ip.spec.fmu.resolve()
            if path not in unzipped:
                target = extraction_folder(tmp, k)  # never the instance name (a crash)
                try:
                    unzipped[path] = safe_extract(path, target, skip=unused_at_run_time)
                except ArchiveError as exc:
                    raise FMULoadError(
                        f"cannot extract the FMU: {exc.reason}", path=ip.spec.fmu
                    ) from exc
            slave = make_instance(ip, self.base_step, self._duration())
            slaves.append(slave)
            module_clash.remember(ip.spec.fmu, ip.modules)  # before pythonfmu imports them
            slave.load(unzipped[path], self.fmu_logging)

    def _initialize(
        self,
        plan: Plan,
        slaves: list[Instance],
        recorder: Recorder,
        writer: RowWriter | None,
        algorithm: Algorithm,
    ) -> RunContext:
        """Initialize all instances, propagate at t0, record the first row; return the run.

        The value array holds time (slot 0) and every value read from the FMUs; their output
        buffers are views into it. The algorithm's :meth:`~Algorithm.initialize` runs while
        every instance is still in initialization mode, its parameters set.
        """
        t0 = self.start_time
        state = np.zeros(plan.n_slots)
        state_c = (ctypes.c_double * plan.n_slots).from_buffer(state)
        for slave in slaves:
            slave.allocate(state, state_c)
        by_name = {s.name: s for s in slaves}
        ctx = RunContext(
            plan=plan,
            instances=[by_name[name] for name in plan.order],
            state=state,
            state_c=state_c,
            recorder=recorder,
            writer=writer,
            start_time=t0,
            base_step=self.base_step,
            progress=self.progress,
            real_time=self.real_time,
        )
        for slave in slaves:
            slave.setup_experiment(t0)
            for v, value in slave.plan.params_before_init:
                slave.set_value(v, value, t0)
        for slave in slaves:
            slave.enter_initialization(t0)
            for v, value in slave.plan.params_in_init:
                slave.set_value(v, value, t0)
        algorithm.initialize(ctx)
        for slave in slaves:
            slave.exit_initialization(t0)
        # Initial propagation: read everything once so inputs fed "backwards" (from instances
        # later in the order, which never feed a direct feedthrough) get a value, then go in
        # execution order so feedthrough chains settle at t0.
        for slave in slaves:
            exchange(slave.hot, t0, slave.state_c, inputs=False)
        for slave in ctx.instances:
            exchange(slave.hot, t0, state_c)
        ctx.record(t0)
        return ctx


# A run whose recorded rows would hold more than this in memory is told so before it starts.
MEMORY_WARNING_BYTES = 2 * 1024**3


def recorded_bytes(plan: Plan) -> int:
    """Memory the recorded rows of a complete run take: 8 bytes per value (time included)."""
    return plan.n_rows * (len(plan.record_names) + 1) * 8


def _warn_of_memory(plan: Plan, output_csv: Path | None) -> None:
    """Say before the first step how much a long run records (docs/reliability.md, Memory).

    The result keeps every recorded row (beyond 256 MiB in a memory-mapped temporary file, see
    :class:`~wmr_cosim.engine.results.Recorder`; the CSV is streamed besides): a run at a short
    record interval needs that much space.
    """
    size = recorded_bytes(plan)
    if size <= MEMORY_WARNING_BYTES:
        return
    log.warning(
        "this run records %d rows of %d values: %.1f GiB by the end, beyond 256 MiB in a "
        "memory-mapped file in the temporary folder%s; raise record_interval or record fewer "
        "variables if that is more than intended (docs/reliability.md, Memory)",
        plan.n_rows,
        len(plan.record_names) + 1,
        size / 1024**3,
        f" (and streamed to {output_csv})" if output_csv is not None else "",
    )


def _termination(slaves: Sequence[Instance], t_end: float) -> Termination | None:
    """The first request to end the run, if an instance made one (logged at INFO)."""
    asked = [s for s in slaves if s.terminated_at is not None]
    if not asked:
        return None
    first = min(asked, key=lambda s: s.terminated_at or 0.0)
    assert first.terminated_at is not None
    termination = Termination(first.name, first.terminated_at, t_end)
    log.info("%s", termination)
    return termination
