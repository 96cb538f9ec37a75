"""Where the cells run: in this process, a local process pool, or a Dask cluster.

Every executor takes the same list of tasks (a module-level function and its arguments)
and yields ``(index, result)`` as tasks finish, in any order; the caller stores each
result at once, so an interruption keeps what finished. Results do not depend on the
executor: the tasks are deterministic functions of their arguments
(:mod:`collabslam.sweep.tasks`).

- :class:`InlineExecutor`: one worker, this process (no start-up cost).
- :class:`PoolExecutor`: ``multiprocessing`` pool of N processes (forkserver start, so no
  worker inherits the parent's threads); workers ignore SIGINT, the parent terminates them
  on Ctrl-C.
- :class:`DaskExecutor`: an existing ``distributed`` scheduler (``tcp://host:port``) or a
  ``LocalCluster`` of N single-threaded worker processes. Needs the optional extra
  ``collabslam[distributed]``. Large arguments (map pairs) are scattered once per object.
  Inputs named by path (a scenario's map) must be readable at the same path on the
  workers; results come back through the scheduler.
"""

from __future__ import annotations

import multiprocessing
import queue
import signal
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

from collabslam.errors import SweepError

Task = tuple[Callable[..., Any], tuple[Any, ...]]

#: Seconds to wait for a Dask scheduler before giving up.
CONNECT_TIMEOUT_S = 10.0
DASK_MISSING = (
    "the Dask executor needs the optional 'distributed' packages, which are not installed: "
    "pip install 'collabslam[distributed]'"
)


class Executor(Protocol):
    """Runs tasks; yields (index, result) as they finish."""

    name: str
    workers: int

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, Any]]: ...

    def close(self) -> None: ...


def call(fn: Callable[..., Any], *args: Any) -> Any:
    """Run one task on a worker (with the worker's one-time setup)."""
    from collabslam.sweep.tasks import worker_setup

    worker_setup()
    return fn(*args)


class InlineExecutor:
    """Tasks one after another in this process."""

    name = "inline"
    workers = 1

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, Any]]:
        for i, (fn, args) in enumerate(tasks):
            yield i, call(fn, *args)

    def close(self) -> None:
        pass


def _pool_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class PoolExecutor:
    """A local process pool of ``workers`` processes (started on first use)."""

    name = "pool"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise SweepError(f"workers must be >= 1, got {workers}", key="workers")
        self.workers = workers
        self._pool: Any = None

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, Any]]:
        if not tasks:
            return
        if self._pool is None:
            ctx = multiprocessing.get_context("forkserver")
            self._pool = ctx.Pool(self.workers, initializer=_pool_init)
        done: queue.Queue[tuple[int, bool, Any]] = queue.Queue()
        for i, (fn, args) in enumerate(tasks):
            self._pool.apply_async(
                call,
                (fn, *args),
                callback=lambda r, i=i: done.put((i, True, r)),
                error_callback=lambda e, i=i: done.put((i, False, e)),
            )
        for _ in range(len(tasks)):
            i, ok, value = done.get()
            if not ok:
                raise value
            yield i, value

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None


class DaskExecutor:
    """A Dask distributed client: to ``address``, or to a new LocalCluster of ``local``
    worker processes (one thread each)."""

    def __init__(
        self,
        *,
        address: str | None = None,
        local: int | None = None,
        processes: bool = True,
        timeout_s: float = CONNECT_TIMEOUT_S,
    ) -> None:
        # the arguments first: a bad one is named whether or not Dask is installed
        if (address is None) == (local is None):
            raise SweepError("a Dask executor needs a scheduler address or a worker count")
        if local is not None and local < 1:
            raise SweepError(f"Dask workers must be >= 1, got {local}", key="dask_local")
        if address is not None and not address.startswith(
            ("tcp://", "tls://", "inproc://", "ucx://")
        ):
            raise SweepError(
                f"scheduler address {address!r} must look like tcp://HOST:PORT", key="scheduler"
            )
        try:
            import distributed
        except ImportError:
            raise SweepError(DASK_MISSING) from None
        self._cluster: Any = None
        self.client: Any = None
        if local is not None:
            import dask

            # the workers' statistical profiler samples every thread's stack every 10 ms
            # and takes the GIL to do it: it more than doubled the merges' CPU time here
            # and Dask's default MALLOC_TRIM_THRESHOLD_ for workers fixes glibc's mmap
            # threshold, so every large numpy array is a fresh mmap (page faults)
            settings = {
                "distributed.worker.profile.enabled": False,
                "distributed.nanny.pre-spawn-environ": {
                    "OMP_NUM_THREADS": 1,
                    "MKL_NUM_THREADS": 1,
                    "OPENBLAS_NUM_THREADS": 1,
                },
            }
            with dask.config.set(settings):
                self._cluster = distributed.LocalCluster(
                    n_workers=local,
                    threads_per_worker=1,
                    processes=processes,
                    dashboard_address=None,
                    silence_logs=50,
                )
            self.name = f"dask-local:{local}"
            target: Any = self._cluster
        else:
            assert address is not None
            self.name = f"dask:{address}"
            target = address
            _reachable(address, timeout_s)
        try:
            self.client = distributed.Client(target, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError) as exc:
            self.close()
            raise SweepError(
                f"cannot reach the Dask scheduler within {timeout_s:g} s "
                f"({type(exc).__name__}: {exc})",
                key="scheduler",
            ) from None
        except Exception as exc:  # something answered, but not a Dask scheduler
            self.close()
            raise SweepError(
                f"{address or 'the local cluster'} did not answer as a Dask scheduler "
                f"({type(exc).__name__}: {str(exc)[:120]})",
                key="scheduler",
            ) from None
        info = self.client.scheduler_info()
        self.workers = max(1, len(info.get("workers", {})))

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        from collabslam.sweep.tasks import PairData

        scattered: dict[int, Any] = {}

        def ship(arg: Any) -> Any:
            if isinstance(arg, PairData):
                if id(arg) not in scattered:
                    scattered[id(arg)] = self.client.scatter(arg, hash=False)
                return scattered[id(arg)]
            return arg

        futures = [
            self.client.submit(call, fn, *(ship(a) for a in args), pure=False) for fn, args in tasks
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                yield index[fut.key], fut.result()
        finally:
            self.client.cancel(futures)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


def _reachable(address: str, timeout_s: float) -> None:
    """Refuse a ``tcp://HOST:PORT`` nobody listens on before a Dask client is made for it
    (a client that failed to connect keeps its event loop thread alive for a while)."""
    import socket
    from urllib.parse import urlsplit

    if not address.startswith("tcp://"):
        return
    parts = urlsplit(address)
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise SweepError(
            f"scheduler address {address!r} must look like tcp://HOST:PORT", key="scheduler"
        )
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise SweepError(
            f"cannot reach the Dask scheduler within {timeout_s:g} s ({type(exc).__name__}: "
            f"{exc.strerror or exc})",
            key="scheduler",
        ) from None


def make_executor(
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    timeout_s: float = CONNECT_TIMEOUT_S,
) -> Executor:
    """The executor of the options: a scheduler address, a LocalCluster size, or a local
    pool of ``workers`` (default: the CPU count; 1 runs in this process)."""
    import os

    if scheduler is not None and dask_local is not None:
        raise SweepError("give a scheduler address or a local Dask cluster, not both")
    if scheduler is not None or dask_local is not None:
        if workers is not None:
            raise SweepError("a worker count is for the local pool; Dask sizes its own")
        return DaskExecutor(address=scheduler, local=dask_local, timeout_s=timeout_s)
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise SweepError(f"must be >= 1, got {n}", key="workers")
    return InlineExecutor() if n == 1 else PoolExecutor(n)
