"""Where runs execute: in this process, in a local process pool, or on a Ray cluster.

Every executor takes *chunks* (lists of run dicts) and hands back ``(chunk, results)`` pairs as
chunks finish, in any order; a chunk whose worker died comes back with a :class:`WorkerDied`
instead of results. All run the same function, :func:`searchtrack.experiments.worker.run_chunk`,
so a run gives the same metrics whichever executor ran it.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from typing import Any

from searchtrack.errors import ConfigError
from searchtrack.experiments.worker import init_local_worker, run_chunk

Chunk = list[dict[str, Any]]
Completed = list[tuple[Chunk, "list[dict[str, Any]] | WorkerDied"]]


class WorkerDied(Exception):
    """The process running a chunk died (crash, out of memory, killed)."""


class Executor(ABC):
    """Runs chunks of runs, ``slots`` at a time."""

    slots: int = 1
    description: str = ""

    @abstractmethod
    def submit(self, chunk: Chunk) -> None:
        """Start a chunk."""

    @abstractmethod
    def pending(self) -> int:
        """Chunks submitted and not yet handed back."""

    @abstractmethod
    def completed(self, timeout_s: float) -> Completed:
        """Chunks finished within ``timeout_s`` (possibly none)."""

    def close(self, cancel: bool = False) -> None:  # noqa: B027 (optional hook)
        """Release workers; ``cancel`` drops chunks not yet started."""


def _one_thread():
    """One BLAS/OpenMP thread while a chunk runs in this process (restored afterwards)."""
    import contextlib

    try:
        from threadpoolctl import threadpool_limits

        return threadpool_limits(limits=1)
    except Exception:
        return contextlib.nullcontext()


class InlineExecutor(Executor):
    """Runs each chunk in this process when asked for results (``--workers 1``)."""

    description = "this process"

    def __init__(self) -> None:
        self._queue: list[Chunk] = []

    def submit(self, chunk: Chunk) -> None:
        self._queue.append(chunk)

    def pending(self) -> int:
        return len(self._queue)

    def completed(self, timeout_s: float) -> Completed:
        if not self._queue:
            return []
        chunk = self._queue.pop(0)
        with _one_thread():
            results = run_chunk(chunk, prepare=False)
        return [(chunk, results)]


class LocalExecutor(Executor):
    """A pool of worker processes on this machine (``concurrent.futures``, spawned).

    Args:
        workers: processes (default ``os.cpu_count()``).
    """

    def __init__(self, workers: int | None = None) -> None:
        self.slots = workers or os.cpu_count() or 1
        self.description = f"{self.slots} local processes"
        self._futures: dict[Any, Chunk] = {}
        self._pool = self._new_pool()

    def _new_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the parent runs threads (progress display, SQLite) that fork would
        # copy in whatever state they are in.
        return ProcessPoolExecutor(
            max_workers=self.slots,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=init_local_worker,
        )

    def submit(self, chunk: Chunk) -> None:
        self._futures[self._pool.submit(run_chunk, chunk)] = chunk

    def pending(self) -> int:
        return len(self._futures)

    def completed(self, timeout_s: float) -> Completed:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        if not self._futures:
            return []
        done, _ = wait(self._futures, timeout=timeout_s, return_when=FIRST_COMPLETED)
        out: Completed = []
        broken = False
        for fut in done:
            chunk = self._futures.pop(fut)
            try:
                out.append((chunk, fut.result()))
            except BrokenProcessPool as exc:
                broken = True
                out.append((chunk, WorkerDied(f"worker process died ({exc})")))
        if broken:
            # Every chunk in flight is lost with the pool; hand them all back and start afresh.
            for fut, chunk in list(self._futures.items()):
                out.append((chunk, WorkerDied("worker pool broke while this chunk ran")))
                del self._futures[fut]
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
        return out

    def close(self, cancel: bool = False) -> None:
        """Shut the pool down; ``cancel`` (an interruption) also stops the workers at once:
        their chunks are not stored, so they are simply run again on resume."""
        if cancel:
            # A SIGTERM reaches only this process (a terminal's Ctrl-C reaches the whole
            # group); the pool has no public way to stop busy workers.
            procs = list((getattr(self._pool, "_processes", None) or {}).values())
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.join(timeout=5)
        self._pool.shutdown(wait=True, cancel_futures=cancel)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "the Ray backend needs Ray, which is not installed: pip install 'searchtrack[ray]'"
        ) from None
    return ray


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a ``host:port`` nobody listens on (Ray itself would retry for ever)."""
    import socket

    target = address.removeprefix("ray://")
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        return  # "auto" and friends: Ray resolves them
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ConfigError(
            f"cannot reach a Ray cluster at {address}: {exc.strerror or exc}"
        ) from None


AUTH_HINT = (
    "if the cluster uses token authentication (the default of `ray start` since Ray 2.59), "
    "set RAY_AUTH_MODE=token here and its token in RAY_AUTH_TOKEN or ~/.ray/auth_token"
)
"""Appended to a failed attach: Ray then reports only "failed to connect"."""


class RayExecutor(Executor):
    """Chunks as Ray tasks (one CPU each), on an existing cluster or a local one.

    Args:
        address: cluster to attach to (``ray://host:10001``, ``host:6379`` or ``auto``); None
            starts a local Ray with ``workers`` CPUs, shut down again by :meth:`close`.
        workers: CPUs of the local Ray (default ``os.cpu_count()``); with ``address``, the
            number of chunks kept in flight per CPU of the cluster is sized from the cluster.

    Attached clusters must have this version of searchtrack installed on every node, and
    files runs read (map files, replayed tracks) at the same paths. A cluster with token
    authentication needs ``RAY_AUTH_MODE=token`` and its token in this process's environment.
    """

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        ray = _import_ray()
        self._ray = ray
        self._started = False
        if address:
            _check_reachable(address)
        if not ray.is_initialized():
            try:
                if address:
                    ray.init(address=address, log_to_driver=False)
                else:
                    # address="local": always a new instance, never a cluster found lying
                    # around on this machine.
                    ray.init(
                        address="local",
                        num_cpus=workers or os.cpu_count() or 1,
                        include_dashboard=False,
                        log_to_driver=False,
                        configure_logging=False,
                    )
            except Exception as exc:  # connection refused, bad address, ...
                where = f"at {address}" if address else "locally"
                msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                if address:
                    msg += f"; {AUTH_HINT}"
                raise ConfigError(f"cannot start Ray {where}: {msg}") from None
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = max(1, cpus if address else (workers or cpus))
        self.description = f"Ray ({'cluster ' + address if address else 'local'}, {cpus} CPUs)"
        self._remote = ray.remote(num_cpus=1, max_retries=0)(run_chunk)
        self._refs: dict[Any, Chunk] = {}

    def submit(self, chunk: Chunk) -> None:
        self._refs[self._remote.remote(chunk)] = chunk

    def pending(self) -> int:
        return len(self._refs)

    def completed(self, timeout_s: float) -> Completed:
        if not self._refs:
            return []
        ray = self._ray
        ready, _ = ray.wait(list(self._refs), num_returns=1, timeout=timeout_s)
        # Collect everything already finished, not just the first.
        if ready:
            more, _ = ray.wait(list(self._refs), num_returns=len(self._refs), timeout=0)
            ready = list(dict.fromkeys([*ready, *more]))
        out: Completed = []
        for ref in ready:
            chunk = self._refs.pop(ref)
            try:
                out.append((chunk, ray.get(ref)))
            except Exception as exc:  # worker crashed or node lost
                out.append((chunk, WorkerDied(f"Ray task failed ({type(exc).__name__})")))
        return out

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for ref in list(self._refs):
                try:
                    self._ray.cancel(ref, force=True)
                except Exception:
                    pass
        self._refs.clear()
        if self._started:
            self._ray.shutdown()


BACKENDS = ("local", "ray")


def check_backend(backend: str, workers: int | None, ray_address: str | None) -> None:
    """Reject impossible executor options before anything is written."""
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    if backend == "local" and ray_address is not None:
        raise ConfigError("--ray-address needs --backend ray")


def make_executor(
    backend: str, workers: int | None = None, ray_address: str | None = None
) -> Executor:
    """The executor of ``backend`` (``local`` or ``ray``)."""
    check_backend(backend, workers, ray_address)
    if backend == "ray":
        return RayExecutor(ray_address, workers)
    if workers == 1:
        return InlineExecutor()
    return LocalExecutor(workers)
