"""Run a co-simulation in a child process, so that a misbehaving FMU cannot take the caller down.

An FMU is native code loaded into the process that calls it. One that crashes (a segfault,
``exit()``) ends that process, and one that hangs in ``fmi2DoStep`` cannot be interrupted
(pythonfmu FMUs do not even react to Ctrl-C). :func:`run_isolated` therefore runs
:meth:`CoSimulation.run <wmr_cosim.engine.master.CoSimulation.run>` in a fresh Python interpreter
(``python -m wmr_cosim.engine.isolate``), and the caller only waits:

- the child writes the results CSV as the run goes (the master's ``output_csv``: rows
  flushed to ``FILE.partial`` at least every second of wall time);
- it reports back the :class:`~wmr_cosim.engine.results.Result`, or the exception the run raised
  (an :class:`~wmr_cosim.errors.FMUError` is re-raised in the caller unchanged);
- if it dies without reporting (killed by a signal, or exited), or does not finish within
  ``timeout`` seconds (then it is killed), :class:`IsolatedRunError` says how it ended, the
  Python stack it was in (from :mod:`faulthandler`: for a pythonfmu FMU this shows the FMU's
  own code and the extracted FMU, named after the instance), and where the rows computed
  before are: ``FILE.partial`` is cut after its last complete row and renamed to ``FILE``;
- the child's temporary folders (the extracted FMUs) are removed in every case, also when the
  child could not remove them itself.

The co-simulation is sent to the child with :mod:`pickle`: its sources must be picklable (the
scenario-file sources of :mod:`wmr_cosim.engine.sources` are; a lambda is not). What comes
back is never unpickled: the child runs the FMUs' code, so its outcome is untrusted; it
reports in JSON (status, exception class name, message, plain fields) with the rows in a CSV
beside it, and only exception classes of this package or Python's built-ins are rebuilt.
"""

from __future__ import annotations

import builtins
import contextlib
import faulthandler
import functools
import json
import logging
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmr_cosim.engine import interrupts
from wmr_cosim.engine.results import Result, partial_path
from wmr_cosim.errors import IsolatedRunError, WmrCosimError

if TYPE_CHECKING:
    from wmr_cosim.engine.master import CoSimulation

__all__ = ["IsolatedRunError", "run_here_or_isolated", "run_isolated"]

log = logging.getLogger(__name__)

_ROWS_NAME = "rows.csv"  # the child's result rows, beside its outcome
_OUTCOME_LIMIT = 16 * 1024**2  # bytes of outcome JSON read (messages, logs, a traceback)
_STOP_WAIT = 5.0  # s an interrupted child gets to save its rows before it is killed
_STACK_FRAMES = 4  # innermost frames quoted in an IsolatedRunError
_DUMP_WAIT = 1.0  # s to let the child dump its stack before it is killed
#: A line of a faulthandler dump that names a Python frame (file, line, function).
FRAME_LINE = re.compile(r'^\s*File "(?P<file>[^"]+)", line (?P<line>\d+) in (?P<func>\S+)')
# the master's extraction folder of an FMU: wmr_cosim_XXXX/<index of its first instance>/
_EXTRACTED = re.compile(r"wmr_cosim_[^/\\]+[/\\](?P<index>\d+)[/\\]resources[/\\]")


def signal_name(number: int) -> str:
    """The name of signal ``number`` (``SIGSEGV``), or ``signal N``."""
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


def run_isolated(
    sim: CoSimulation,
    *,
    timeout: float | None = None,
    python: str | None = None,
    memory_limit: int | None = None,
) -> Result:
    """Run ``sim`` in a child process and return its :class:`Result`.

    ``timeout`` is the wall-clock limit of the whole run in seconds (None: wait for ever).
    The scenario is checked here first (nothing is loaded), so that bad input is reported as
    without isolation. Errors of the run (:class:`~wmr_cosim.errors.FMUError` and the other
    :class:`~wmr_cosim.errors.WmrCosimError`) are re-raised here, with ``err.result`` read
    back from ``sim.output_csv`` if there is one; a crash, an exit without a result or a
    timeout raise :class:`IsolatedRunError`. ``python`` is the interpreter of the child
    (default: this one).
    """
    if memory_limit is not None and not (isinstance(memory_limit, int) and memory_limit > 0):
        raise WmrCosimError(
            f"--memory-limit must be a positive number of bytes, got {memory_limit!r}"
        )
    if timeout is not None and not timeout > 0:
        raise WmrCosimError(f"--timeout must be a positive number of seconds, got {timeout!r}")
    sim.check()
    job = sim  # its extraction folders are not pickled (CoSimulation.__getstate__)
    job_log_level = logging.getLogger().getEffectiveLevel()
    try:
        payload = pickle.dumps({"sim": job, "log_level": job_log_level})
    except Exception as exc:
        raise WmrCosimError(
            f"cannot run the co-simulation in a child process: it is not picklable ({exc}); "
            "use sources from wmr_cosim.engine.sources or module-level functions instead of lambdas"
        ) from exc

    root = Path(tempfile.mkdtemp(prefix="wmr_cosim_isolate_"))
    try:
        return _supervise(sim, payload, root, timeout, python or sys.executable, memory_limit)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def run_here_or_isolated(
    sim: CoSimulation,
    *,
    isolate: bool = False,
    timeout: float | None = None,
    memory_limit: int | None = None,
) -> Result:
    """Run ``sim`` in this process, or in a child process if asked or if it must.

    It must when one of its pythonfmu FMUs would run code another FMU already loaded into
    this process under the same module name (``sim.module_clashes()``,
    :mod:`wmr_cosim.engine.module_clash`); that is said in a warning.
    """
    if isolate or timeout is not None or memory_limit is not None:
        return run_isolated(sim, timeout=timeout, memory_limit=memory_limit)
    clashes = sim.module_clashes()
    if clashes:
        log.warning(
            "running this co-simulation in its own process (as with --isolate): %s",
            clashes[0],
        )
        return run_isolated(sim)
    return sim.run()


def _limit_memory(limit: int) -> None:
    """In the child before it starts: its address space may not grow beyond ``limit`` bytes."""
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _supervise(
    sim: CoSimulation,
    payload: bytes,
    root: Path,
    timeout: float | None,
    python: str,
    memory_limit: int | None = None,
) -> Result:
    job_file, outcome_file, stack_file = root / "job.pkl", root / "outcome.json", root / "stack.txt"
    child_tmp = root / "tmp"  # the child's TMPDIR: its extraction folders die with root
    child_tmp.mkdir()
    job_file.write_bytes(payload)
    env = {**os.environ, "TMPDIR": str(child_tmp), "TEMP": str(child_tmp), "TMP": str(child_tmp)}
    cmd = [
        python,
        "-m",
        "wmr_cosim.engine.isolate",
        str(job_file),
        str(outcome_file),
        str(stack_file),
    ]
    started = time.monotonic()
    limit = None if memory_limit is None else functools.partial(_limit_memory, memory_limit)
    # its own process group: a timeout ends it with everything it forked, and signals reach
    # it only through this process (forwarded below), the same way from a terminal or a kill
    proc = subprocess.Popen(cmd, env=env, preexec_fn=limit, start_new_session=True)
    timed_out = False
    try:
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            _stop(proc, stack_file)
    except BaseException as exc:  # SIGINT/SIGTERM (interrupts.py) or worse: stop the child too
        if proc.poll() is None:
            with contextlib.suppress(OSError):  # it saves its rows and reports, or hangs
                proc.send_signal(getattr(exc, "signum", signal.SIGINT))
        try:
            proc.wait(timeout=_STOP_WAIT)
        except subprocess.TimeoutExpired:
            _stop(proc)
        _kill_group(proc)  # what it forked, if anything is left
        _finish_partial(sim.output_csv)
        raise
    wall = time.monotonic() - started
    _kill_group(proc)  # anything an FMU forked and left running

    outcome = _read_outcome(outcome_file)
    if outcome is not None and not timed_out:
        rows = root / _ROWS_NAME
        if outcome["status"] == "ok":
            rows_read = _read_csv(rows)
            if rows_read is None:
                raise WmrCosimError(f"the co-simulation process wrote no rows to {rows}")
            ended = outcome.get("termination")  # an FMU's request to end, if any
            if isinstance(ended, dict):
                from wmr_cosim.engine.master import Termination

                ended = Termination(**ended)
            sim.termination = ended
            columns = outcome.get("columns", {})
            return Result(rows_read.data, termination=sim.termination, **columns)
        exc = _rebuild_exception(outcome)
        if isinstance(exc, WmrCosimError) and memory_limit is not None:
            exc.append_detail(
                f"the co-simulation process could map at most {memory_limit / 2**20:g} MiB "
                "(--memory-limit): an allocation beyond that fails inside it"
            )
        if isinstance(exc, WmrCosimError):
            exc.result = _read_csv(rows) if outcome.get("partial") else _read_csv(sim.output_csv)
        raise exc

    # The child ended without a word: crashed, exited, or was stopped by us.
    if sim.progress:  # its progress bar was cut off in the middle of a line
        sys.stderr.write("\n")
    stack = _parse_stack(stack_file)
    code = proc.returncode
    if timed_out:
        what = f"did not finish within the timeout of {timeout:g} s and was killed"
    elif code is not None and code < 0:
        what = f"was killed by {signal_name(-code)} (the process crashed)"
    else:
        what = f"exited with status {code} without reporting a result (an FMU called exit?)"
    message = f"the co-simulation process {what} after {wall:.3g} s of wall time"
    if stack:
        message += "; it was in: " + " <- ".join(stack)
        instance = _instance_in(stack, [spec.name for spec in sim.instances])
        if instance:
            message += f" (code of the FMU extracted for instance '{instance}')"
    csv, rows, t_last = _finish_partial(sim.output_csv)
    if rows:
        message += f"; the {rows} rows computed up to t={t_last:.12g} were saved to {csv}"
    elif sim.output_csv is not None:
        message += "; no rows had been saved"
    err = IsolatedRunError(message, returncode=code, timed_out=timed_out, stack=stack, csv=csv)
    err.result = _read_csv(csv) if rows else None
    raise err


def _stop(proc: subprocess.Popen, stack_file: Path | None = None) -> None:
    """Kill the child (ours, by its pid); first ask it to dump its Python stack."""
    if stack_file is not None and hasattr(signal, "SIGUSR1") and proc.poll() is None:
        try:
            proc.send_signal(signal.SIGUSR1)
        except OSError:
            pass
        else:  # faulthandler writes the dump at once, from the signal handler
            deadline = time.monotonic() + _DUMP_WAIT
            size = -1
            while time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.05)
                now = stack_file.stat().st_size if stack_file.exists() else 0
                if now and now == size:
                    break
                size = now
    _kill_group(proc)
    proc.wait()


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL the child's process group (it leads its own session): it and what it forked."""
    with contextlib.suppress(OSError):  # all gone already
        os.killpg(proc.pid, signal.SIGKILL)


def _read_outcome(path: Path) -> dict[str, Any] | None:
    """The child's outcome: JSON (with the rows in a CSV beside it), never pickle.

    The child runs the FMUs' code, so what it writes is untrusted: unpickling it would let an
    FMU run code in this process. JSON and CSV can only be data.
    """
    try:
        with path.open("rb") as fh:
            outcome = json.loads(fh.read(_OUTCOME_LIMIT))
        if not isinstance(outcome, dict) or outcome.get("status") not in ("ok", "error"):
            raise ValueError("not an outcome")
        return outcome
    except FileNotFoundError:
        return None
    except Exception as exc:  # a half-written or unreadable outcome: treat as no outcome
        log.warning("could not read the child's outcome %s: %s", path, exc)
        return None


def _error_classes() -> dict[str, type[BaseException]]:
    """The exception classes an outcome may name: ours (any WmrCosimError) and built-ins."""
    found: dict[str, type[BaseException]] = {"Interrupted": interrupts.Interrupted}
    pending: list[type[BaseException]] = [WmrCosimError]
    while pending:
        cls = pending.pop()
        found.setdefault(cls.__name__, cls)
        pending += cls.__subclasses__()
    for name in dir(builtins):
        obj = getattr(builtins, name)
        if isinstance(obj, type) and issubclass(obj, BaseException):
            found.setdefault(name, obj)
    return found


def _rebuild_exception(outcome: dict[str, Any]) -> BaseException:
    """The child's exception, rebuilt from its class name, message and plain fields."""
    cls = _error_classes().get(str(outcome.get("type")))
    message = str(outcome.get("message", ""))
    exc: BaseException
    if cls is None:
        exc = WmrCosimError(f"{outcome.get('type', 'error')}: {message}")
    else:
        exc = cls.__new__(cls)
        BaseException.__init__(exc, message)
        for key, value in (outcome.get("fields") or {}).items():
            if isinstance(value, dict) and set(value) == {"path"}:
                value = Path(value["path"])
            setattr(exc, key, value)
    if not isinstance(exc, WmrCosimError) and outcome.get("traceback"):
        exc.add_note("in the co-simulation process:\n" + outcome["traceback"].rstrip())
    return exc


def _parse_stack(path: Path) -> list[str]:
    """Innermost frames of the main thread in a faulthandler dump, as 'func (file:line)'.

    The main thread is the one that runs ``_child_main`` (a progress bar adds a thread).
    """
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return []
    threads: list[list[tuple[str, str]]] = []
    for line in text.splitlines():
        if "most recent call first" in line:
            threads.append([])
            continue
        match = FRAME_LINE.match(line)
        if threads and match:
            where = f"{match['func']} ({match['file']}:{match['line']})"
            threads[-1].append((match["func"], where))
    for frames in threads:
        if any(func == "_child_main" for func, _ in frames):
            return [text for _, text in frames[:_STACK_FRAMES]]
    return [text for _, text in threads[0][:_STACK_FRAMES]] if threads else []


def _instance_in(stack: list[str], instances: list[str]) -> str | None:
    for frame in stack:
        match = _EXTRACTED.search(frame)
        if match and int(match["index"]) < len(instances):
            return instances[int(match["index"])]
    return None


def _finish_partial(output_csv: Path | None) -> tuple[Path | None, int, float]:
    """Turn the child's ``FILE.partial`` into ``FILE``: (path, data rows, last time).

    The last line is dropped if the child died in the middle of writing it. With no data
    rows the partial file is removed and an older ``FILE`` is left as it was.
    """
    if output_csv is None:
        return None, 0, 0.0
    partial = partial_path(Path(output_csv))
    try:
        data = partial.read_bytes()
    except FileNotFoundError:
        return None, 0, 0.0
    end = data.rfind(b"\n") + 1
    lines = data[:end].splitlines()
    rows = len(lines) - 1
    if rows < 1:
        partial.unlink(missing_ok=True)
        return None, 0, 0.0
    if end != len(data):
        with partial.open("r+b") as fh:
            fh.truncate(end)
    os.replace(partial, output_csv)
    try:
        t_last = float(lines[-1].split(b",", 1)[0])
    except ValueError:
        t_last = float("nan")
    return Path(output_csv), rows, t_last


def _read_csv(path: Path | None) -> Result | None:
    if path is None or not Path(path).is_file():
        return None
    try:
        return Result.from_csv(path)
    except WmrCosimError as exc:
        log.warning("could not read back the partial results: %s", exc)
        return None


# --------------------------------------------------------------------------------------------
# The child.


def _write_outcome(path: Path, outcome: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(outcome, allow_nan=True))
    os.replace(tmp, path)


def _plain_fields(exc: BaseException) -> dict[str, Any]:
    """An exception's attributes that JSON can carry (paths as {"path": ...}); not its rows."""
    fields: dict[str, Any] = {}
    for key, value in vars(exc).items():
        if key == "result" or key.startswith("_"):
            continue
        if isinstance(value, Path):
            value = {"path": str(value)}
        try:
            json.dumps(value)
        except (TypeError, ValueError):
            continue
        fields[key] = value
    return fields


def _child_main(argv: list[str]) -> int:
    """``python -m wmr_cosim.engine.isolate JOB OUTCOME STACK``: run the pickled co-simulation."""
    job_file, outcome_file, stack_file = (Path(a) for a in argv)
    interrupts.install()  # SIGINT/SIGTERM from the parent: stop between steps, keep the rows
    stack_fh = stack_file.open("w")
    faulthandler.enable(file=stack_fh, all_threads=True)  # segfault, abort, ...
    if hasattr(signal, "SIGUSR1"):  # the parent's request before it kills us on a timeout
        faulthandler.register(signal.SIGUSR1, file=stack_fh, all_threads=True, chain=False)
    job = pickle.loads(job_file.read_bytes())
    logging.basicConfig(
        level=job["log_level"], format="%(name)s: %(levelname)s: %(message)s", stream=sys.stderr
    )
    sim = job["sim"]
    rows = outcome_file.with_name(_ROWS_NAME)
    try:
        with sim:
            result = sim.run()
    except BaseException as exc:  # report everything, KeyboardInterrupt included
        partial = getattr(exc, "result", None)
        if isinstance(partial, Result):
            partial.to_csv(rows)
        _write_outcome(
            outcome_file,
            {
                "status": "error",
                "partial": isinstance(partial, Result),
                "type": type(exc).__name__,
                "message": str(exc.args[0]) if len(exc.args) == 1 else str(exc),
                "fields": _plain_fields(exc),
                "traceback": "".join(traceback.format_exception(exc)),
            },
        )
        return 2 if isinstance(exc, WmrCosimError) else 1
    result.to_csv(rows)  # exact: floats as repr
    _write_outcome(
        outcome_file,
        {
            "status": "ok",
            "termination": None if sim.termination is None else asdict(sim.termination),
            "columns": {"units": result.units, "integer_names": sorted(result.integer_names)},
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
