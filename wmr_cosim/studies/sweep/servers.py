"""Run servers: the processes in which the co-simulations actually run."""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from wmr_cosim.errors import WmrCosimError

if TYPE_CHECKING:
    pass
from wmr_cosim.studies.sweep.plan import with_fmus
from wmr_cosim.studies.sweep.spec import LOG_LIMIT, SERVER_START_TIMEOUT, STACK_DUMP_WAIT


def _send(fh: IO[bytes], obj: Any) -> None:
    blob = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(struct.pack("<Q", len(blob)) + blob)
    fh.flush()


def _recv(fh: IO[bytes]) -> Any:
    """The next message, or None at end of file (the other side is gone)."""
    head = fh.read(8)
    if len(head) < 8:
        return None
    (size,) = struct.unpack("<Q", head)
    body = fh.read(size)
    if len(body) < size:
        return None
    return pickle.loads(body)


# A run server's answer when the run's FMUs clash with modules it has loaded: the server ends
# and the parent runs the task in a new one (wmr_cosim/engine/module_clash.py).
_FRESH_PROCESS = "fresh_process"


def _watch_parent(parent: int) -> None:
    # a server stuck in a hanging FMU never reads its pipe again: leave when the parent is gone
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def serve() -> None:
    """Main of a run server: run the co-simulations read from stdin, answer on stdout."""
    import faulthandler

    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything an FMU prints goes to the log, never into the answers
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    faulthandler.enable(file=sys.stderr)  # a crash leaves the Python stack in the log
    if hasattr(signal, "SIGUSR1"):  # the parent's request before it kills us on a timeout
        faulthandler.register(signal.SIGUSR1, file=sys.stderr, chain=False)
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    logging.basicConfig(
        level=logging.WARNING, stream=sys.stderr, format="%(name)s: %(levelname)s: %(message)s"
    )
    from wmr_cosim.engine import master  # noqa: F401  imported once, not per run

    tasks = sys.stdin.buffer
    _send(answers, {"ready": os.getpid()})
    while True:
        task = _recv(tasks)
        if task is None:
            # end without the interpreter's teardown: it would run the FMU libraries' unload
            # hooks, which abort some finished processes (docs/importing.md), and costs time
            answers.close()
            sys.stderr.flush()
            os._exit(0)
        print(f"--- run {task['index']} ({task['run_id']})", file=sys.stderr, flush=True)
        reply = _execute(task)
        _send(answers, reply)
        if reply["status"] == _FRESH_PROCESS:  # the parent starts a new server for this run
            answers.close()
            sys.stderr.flush()
            os._exit(0)


def _execute(task: dict[str, Any]) -> dict[str, Any]:
    """Run one co-simulation (in a run server) and return what the table needs."""
    from wmr_cosim.errors import FMUError
    from wmr_cosim.robot.roles import Roles
    from wmr_cosim.studies.compare import variant_metrics

    started = time.perf_counter()
    reply: dict[str, Any] = {"status": "ok", "error": None, "metrics": {}, "t_end": None}
    result = None
    try:
        scenario = task["scenario"]
        runnable = with_fmus(scenario, task["fmus"])
        with runnable.cosimulation(rebuild=False, fmu_logging=task["fmu_logging"]) as sim:
            clashes = sim.module_clashes()
            if clashes:  # an earlier run loaded another build of a module (module_clash.py)
                print(f"needs a fresh process: {clashes[0]}", file=sys.stderr, flush=True)
                return {"status": _FRESH_PROCESS, "error": clashes[0], "wall_time": 0.0}
            result = sim.run()
        # from the scenario as written: the eq. (12) metric needs to know our path controller
        reply["metrics"] = variant_metrics(result, scenario, Roles(**task["roles"]))
    except WmrCosimError as err:
        reply.update(status="error", error=str(err))
        if err.result is not None:  # the rows computed before the failure
            result = err.result
        if isinstance(err, FMUError):
            reply["t_fail"] = err.time
    except Exception as err:  # a bug somewhere: still one failed run, not a dead sweep
        reply.update(status="error", error=f"{type(err).__name__}: {err}")
    reply["wall_time"] = time.perf_counter() - started
    if result is not None and len(result):
        reply["t_end"] = float(result.time[-1])
        if task["keep"]:
            reply["data"] = result.data
    return reply


class Server:
    """The parent's handle on one run server; :meth:`run` never raises for a run's failure."""

    def __init__(self, log_path: Path, python: str | None = None):
        self.log_path = log_path
        self.python = python or sys.executable
        self.proc: subprocess.Popen | None = None
        self._lock = threading.Lock()
        self._expired = False
        self._aborted = False  # the sweep is being stopped: start nothing, run nothing

    def _start(self) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("ab") as log_fh:
            self.proc = subprocess.Popen(
                [self.python, "-c", "from wmr_cosim.studies.sweep.servers import serve; serve()"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=log_fh,
                # its own process group: a kill (timeout, abort) ends what an FMU forked too
                start_new_session=True,
            )
        timer = threading.Timer(SERVER_START_TIMEOUT, self.kill)
        timer.daemon = True
        timer.start()
        try:
            hello = _recv(self.proc.stdout)
        finally:
            timer.cancel()
        if not (isinstance(hello, dict) and "ready" in hello):
            self.kill()
            raise WmrCosimError(
                f"a sweep worker process could not start; its log {self.log_path} ends with: "
                + " | ".join(_tail(self.log_path, 0, 5))
            )

    def run(self, task: dict[str, Any], timeout: float | None) -> dict[str, Any] | None:
        """Send one run and wait for its answer; a crash or a timeout becomes the answer.

        Returns None if the server was aborted (the run did not happen).
        """
        if self._aborted:
            return None
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        if self._aborted:  # stopped while it was starting
            self.kill()
            return None
        assert self.proc is not None and self.proc.stdin is not None
        try:
            offset = self.log_path.stat().st_size
            if offset > LOG_LIMIT:
                os.truncate(self.log_path, 0)
                offset = 0
        except OSError:
            offset = 0
        self._expired = False
        timer = None
        if timeout is not None:
            timer = threading.Timer(timeout, self._expire)
            timer.daemon = True
            timer.start()
        started = time.monotonic()
        try:
            _send(self.proc.stdin, task)
            reply = _recv(self.proc.stdout)
        except OSError:  # the pipe broke: the server died before reading the task
            reply = None
        finally:
            if timer is not None:
                timer.cancel()
        if reply is not None:
            if self._expired:  # answered just as the timer fired: it is being killed anyway
                self.kill()
            elif reply.get("status") == _FRESH_PROCESS:
                # this server loaded another build of one of the run's pythonfmu modules: it
                # has ended; run the task once more in a new server (a fresh interpreter)
                self.proc.wait()
                self.proc = None
                if not task.get("fresh"):
                    return self.run({**task, "fresh": True}, timeout)
                reply = {**reply, "status": "error"}  # cannot happen in a fresh process
            return reply
        if self._aborted:  # killed by abort(): not a crash of the run
            self.proc = None
            return None
        wall = time.monotonic() - started
        code = self.proc.wait()
        stack = _stack(self.log_path, offset)
        self.proc = None
        where = f"; it was in: {' <- '.join(stack)}" if stack else ""
        if self._expired:
            return {
                "status": "timeout",
                "error": f"did not finish within the timeout of {timeout:g} s of wall time and "
                f"was stopped{where}",
                "wall_time": wall,
            }
        # imported here: it imports NumPy, the CLI need not
        from wmr_cosim.engine.isolate import signal_name

        how = f"was killed by {signal_name(-code)}" if code < 0 else f"exited with status {code}"
        return {
            "status": "crashed",
            "error": f"the worker process {how} during the run (an FMU crashed or called "
            f"exit){where}; its log: {self.log_path}",
            "wall_time": wall,
        }

    def _expire(self) -> None:
        with self._lock:
            proc = self.proc
            if proc is None or proc.poll() is not None:
                return
            self._expired = True
            if hasattr(signal, "SIGUSR1"):
                try:  # ask for the Python stack first (faulthandler answers from the handler)
                    proc.send_signal(signal.SIGUSR1)
                    time.sleep(STACK_DUMP_WAIT)
                except OSError:
                    pass
            self.kill()

    def abort(self) -> None:
        """Stop for good: kill the process; a run in progress returns None."""
        self._aborted = True
        self.kill()

    def kill(self) -> None:
        """Kill the server's process group (ours: it leads its own session), forks included."""
        proc = self.proc
        if proc is not None:
            with contextlib.suppress(OSError):  # all of it ended meanwhile
                os.killpg(proc.pid, signal.SIGKILL)

    def close(self) -> None:
        """Let the server finish (end of its input), kill it if it does not."""
        proc = self.proc
        if proc is None:
            return
        try:
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            self.kill()
            proc.wait()
        self.proc = None


def _tail(path: Path, offset: int, lines: int) -> list[str]:
    try:
        with path.open("rb") as fh:
            fh.seek(offset)
            text = fh.read().decode(errors="replace")
    except OSError:
        return []
    return [line for line in text.splitlines() if line.strip()][-lines:]


def _stack(path: Path, offset: int, frames: int = 3) -> list[str]:
    """The innermost frames of the last faulthandler dump written to a log after offset."""
    from wmr_cosim.engine.isolate import FRAME_LINE  # a faulthandler frame line

    found: list[str] = []
    for line in _tail(path, offset, 400):
        if "most recent call first" in line:
            found = []  # a newer dump: keep only that one
            continue
        match = FRAME_LINE.match(line)
        if match:
            found.append(f"{match['func']} ({Path(match['file']).name}:{match['line']})")
    return found[:frames]
