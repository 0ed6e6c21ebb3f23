"""Backends: where the run servers live (local worker threads, or Dask workers)."""

from __future__ import annotations

import contextlib
import hashlib
import os
import threading
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmr_cosim.errors import WmrCosimError

if TYPE_CHECKING:
    pass
from wmr_cosim.studies.sweep.servers import Server
from wmr_cosim.studies.sweep.spec import RunSpec


class LocalBackend:
    """``workers`` threads, each driving one run server on this machine."""

    def __init__(self, workers: int, log_dir: Path, timeout: float | None):
        from concurrent.futures import ThreadPoolExecutor

        self.workers = workers
        self.timeout = timeout
        self.log_dir = log_dir
        self.stopping = threading.Event()
        self._servers: list[Server] = []
        self._local = threading.local()
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sweep-worker")

    def describe(self) -> str:
        return f"{self.workers} local worker process{'es' if self.workers > 1 else ''}"

    def submit(self, task: dict[str, Any]):
        return self._pool.submit(self._run, task)

    def _run(self, task: dict[str, Any]) -> dict[str, Any] | None:
        server = getattr(self._local, "server", None)
        if server is None:
            with self._lock:  # so that close(abort=True) sees every server
                server = Server(self.log_dir / f"worker-{len(self._servers)}.log")
                self._servers.append(server)
                if self.stopping.is_set():
                    server.abort()
            self._local.server = server
        return server.run(task, self.timeout)

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from concurrent.futures import as_completed

        return as_completed(list(futures))

    def outcome(self, future: Any) -> dict[str, Any] | None:
        return future.result()  # our own code never raises for a run's failure

    def close(self, abort: bool = False) -> None:
        if abort:
            with self._lock:
                self.stopping.set()
                servers = list(self._servers)
            for server in servers:
                server.abort()
        self._pool.shutdown(wait=True, cancel_futures=abort)
        for server in self._servers:
            server.close()


# Dask: each Dask worker thread keeps its own run server across tasks.
_DASK_LOCAL = threading.local()


_FMU_CACHE: dict[str, Path] = {}


_FMU_CACHE_LOCK = threading.Lock()


def private_cache_root() -> Path:
    """The workers' FMU cache: ``$TMPDIR/wmr_cosim_sweep_<uid>``, a folder only its user can
    enter (made 0700; refused if it is a link or belongs to someone else: a predictable path
    in a shared temporary folder that another user made first)."""
    import stat
    import tempfile

    user = os.getuid() if hasattr(os, "getuid") else 0
    root = Path(tempfile.gettempdir()) / f"wmr_cosim_sweep_{user}"
    with contextlib.suppress(FileExistsError):
        root.mkdir(mode=0o700)
    info = os.lstat(root)
    if not stat.S_ISDIR(info.st_mode) or (hasattr(os, "getuid") and info.st_uid != user):
        raise WmrCosimError(
            f"{root}: the sweep workers' FMU cache is not a folder of this user (uid {user}); "
            "remove it or set TMPDIR to a private folder"
        )
    if info.st_mode & 0o077:
        os.chmod(root, 0o700)
    return root


def cached_fmu(root: Path, digest: str, name: str, blob: bytes) -> Path:
    """The FMU ``blob`` (SHA-256 ``digest``) as a file in the cache, checked before use.

    A file already there is used only if its content has that digest; otherwise (changed,
    truncated, planted) it is written anew.
    """
    path = root / "fmus" / digest[:16] / name
    try:
        if hashlib.sha256(path.read_bytes()).hexdigest() == digest:
            return path
    except OSError:
        pass  # not there (or unreadable): write it
    if hashlib.sha256(blob).hexdigest() != digest:
        raise WmrCosimError(f"FMU {name}: the bytes sent do not have the digest {digest}")
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    tmp = path.with_name(f"{name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "xb") as fh:
        fh.write(blob)
    os.replace(tmp, path)
    return path


def _dask_run(
    task: dict[str, Any], fmus: dict[str, str], blobs: dict[str, bytes], timeout: float | None
) -> dict[str, Any]:
    """The function a Dask worker runs for one run: FMU files from ``blobs`` (``task["fmus"]``
    maps instances to digests), then the run in this thread's run server."""
    root = private_cache_root()
    with _FMU_CACHE_LOCK:  # the FMU files reach each worker machine once, with the first task
        for digest, name in fmus.items():
            path = _FMU_CACHE.get(digest)
            if path is None or not path.is_file():
                _FMU_CACHE[digest] = cached_fmu(root, digest, name, blobs[digest])
    task = {**task, "fmus": {n: str(_FMU_CACHE[d]) for n, d in task["fmus"].items()}}
    server = getattr(_DASK_LOCAL, "server", None)
    if server is None:
        log_path = root / "logs" / f"server-{os.getpid()}-{threading.get_ident()}.log"
        server = _DASK_LOCAL.server = Server(log_path)
    reply = server.run(task, timeout)
    reply["worker"] = _dask_worker_address()
    return reply


def _dask_worker_address() -> str | None:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


class DaskBackend:
    """Runs as tasks of a Dask distributed cluster (``distributed.Client(address)``)."""

    def __init__(self, address: str, timeout: float | None, runs: Sequence[RunSpec]):
        try:
            import distributed
        except ImportError:
            raise WmrCosimError(
                "--scheduler needs Dask: pip install 'dask[distributed]' "
                "(or the project's extra: pip install 'wmr-cosim[dask]')"
            ) from None
        self._distributed = distributed
        self.address = address
        self.timeout = timeout
        try:
            self.client = distributed.Client(address, timeout="15s")
        except (OSError, TimeoutError, ValueError) as err:  # ValueError: not an address
            raise WmrCosimError(
                f"cannot reach the Dask scheduler at {address!r}: {err} (expected an address "
                "such as tcp://10.0.0.5:8786)"
            ) from None
        # the FMU files travel with the tasks (once per worker), so workers need no shared disk
        self.fmus: dict[str, str] = {}
        blobs: dict[str, bytes] = {}
        self.digests: dict[str, str] = {}
        for path in {str(p) for run in runs for p in run.fmus.values()}:
            data = Path(path).read_bytes()
            digest = hashlib.sha256(data).hexdigest()
            self.digests[path] = digest
            self.fmus[digest] = Path(path).name
            blobs[digest] = data
        [self.blobs] = self.client.scatter([blobs], broadcast=True)
        self._token = os.urandom(4).hex()
        self._futures: list[Any] = []

    def describe(self) -> str:
        info = self.client.scheduler_info()
        n = len(info.get("workers", {}))
        threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        return f"the Dask cluster at {self.address} ({n} workers, {threads} threads)"

    def submit(self, task: dict[str, Any]):
        digests = {name: self.digests[path] for name, path in task["fmus"].items()}
        future = self.client.submit(
            _dask_run,
            {**task, "fmus": digests},
            self.fmus,
            self.blobs,
            self.timeout,
            key=f"wmr-sweep-{task['run_id']}-{self._token}",
            pure=False,
        )
        self._futures.append(future)
        return future

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        return iter(self._distributed.as_completed(list(futures)))

    def outcome(self, future: Any) -> dict[str, Any] | None:
        from distributed.scheduler import KilledWorker

        try:
            return future.result()
        except KilledWorker as err:  # the Dask worker itself died running it, again and again
            return {"status": "crashed", "error": f"Dask: {err}"}
        except Exception as err:  # the cluster, not the run: stop (the finished runs are kept)
            raise WmrCosimError(
                f"the Dask cluster at {self.address} failed: {type(err).__name__}: {err}"
            ) from err

    def close(self, abort: bool = False) -> None:
        if abort and self._futures:
            self.client.cancel(self._futures)
        self.client.close()
