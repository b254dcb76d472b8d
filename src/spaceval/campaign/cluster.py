"""Where a campaign's tasks run (Dask distributed) and what keeps its rows whole when the cluster misbehaves.

* :func:`connect` — an existing scheduler (``--scheduler ADDRESS``), reached and identified within
  :data:`CONNECT_TIMEOUT_S` or one :class:`~spaceval.errors.SpacevalError` line: Dask's own connection retries
  a refused port until its timeout but then waits without bound for the scheduler's handshake (a port that
  accepts and never answers hangs ``Client(address, timeout=…)`` for ever), and a port that answers something
  else (an HTTP server) makes it allocate a frame of the length it read (MemoryError); so the address is probed
  first (:func:`probe`: connect, handshake and the scheduler's ``identity``, all inside one deadline);
* :func:`check_cluster` / :func:`on_worker` — the scheduler and every worker run the command's spaceval: the
  same version and the same source files (:func:`code_identity`: :func:`~spaceval.campaign.store.code_digest`),
  checked for the scheduler and the workers connected at the start and, in every task, for the workers that join
  later; a mismatch stops the campaign (rows of two codes are never mixed; the scheduler unpickles the tasks, so
  it needs spaceval too). :func:`on_worker` also records which worker flew a run (``worker``);
* :func:`ship` — the context every run shares, held as the **result of a task** rather than scattered: the
  scheduler keeps a task's definition, so when every worker holding the context is gone (all killed, or
  replaced, as batch systems do) a new worker computes it again; a scattered value is lost with its last holder,
  and every run waiting on it is cancelled;
* :func:`as_they_finish` — the results as they finish; while no worker is connected a
  :class:`WorkerWatch` says so once and gives up after its bound (:data:`WORKER_WAIT_S` by default); a run the
  cluster dropped (the scheduler lost, a cancelled task) stops the campaign with one line — rows are only ever
  written for runs that finished, so the same command resumes exactly where it stopped.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import time
from collections.abc import Callable, Iterator
from concurrent.futures import CancelledError, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from spaceval import __version__
from spaceval.campaign.store import code_digest
from spaceval.errors import SpacevalError

logger = logging.getLogger(__name__)

#: seconds within which ``--scheduler ADDRESS`` must answer as a Dask scheduler (a refused port is retried
#: until then, as a scheduler may be starting)
CONNECT_TIMEOUT_S = 10.0
#: seconds a campaign waits while no worker is connected (at the start or after all left) before it stops
WORKER_WAIT_S = 600.0
#: seconds between two looks at the number of connected workers while no result comes
_WATCH_PERIOD_S = 2.0

_HOW_TO_START = "start workers with `dask worker {0} --nthreads 1` (docs/campaigns.md)"


class WorkerMismatch(RuntimeError):
    """Raised in a task on a worker whose spaceval is not the command's (pickled back to the client)."""


@functools.cache
def code_identity() -> tuple[str, str]:
    """``(spaceval version, SHA-256 of its source files)`` of this process, computed once (at its first call:
    what the process imported, even if the files change later)."""
    return __version__, code_digest()


def _describe(ident: Any) -> str:
    version, digest = ident
    return f"spaceval {version}, code {digest[:12]}"


def _one_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def worker_identity() -> tuple[str, str]:
    """Run on the scheduler and on each worker by :func:`check_cluster`."""
    return code_identity()


async def _identity(address: str, timeout_s: float) -> dict[str, Any]:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout_s)  # retries a refused port until the timeout
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def probe(address: str, timeout_s: float | None = None) -> dict[str, Any]:
    """The scheduler's identity at ``address`` (``{"type": "Scheduler", …}``), or a :class:`SpacevalError`
    within ``timeout_s`` (default :data:`CONNECT_TIMEOUT_S`; + 1 s) if nothing answers there as a Dask
    scheduler."""
    timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else float(timeout_s)

    def ask() -> dict[str, Any]:
        return asyncio.run(asyncio.wait_for(_identity(address, timeout_s), timeout_s + 1.0))

    pool = ThreadPoolExecutor(1, thread_name_prefix="spaceval-probe")  # its own event loop, whatever the caller runs
    try:
        reply = pool.submit(ask).result(timeout=timeout_s + 5.0)
    except (TimeoutError, FutureTimeout):
        raise SpacevalError(f"no Dask scheduler answered within {timeout_s:g} s (is it running, and is this its "
                            "address and port?)", where=address) from None
    except OSError as exc:  # refused until the deadline, unresolvable host, closed connection
        raise SpacevalError(f"cannot reach the Dask scheduler within {timeout_s:g} s ({_one_line(exc)})",
                            where=address) from None
    except Exception as exc:  # noqa: BLE001  (whatever another server's bytes make Dask's decoder raise)
        raise SpacevalError(f"does not answer as a Dask scheduler ({_one_line(exc)})", where=address) from None
    finally:
        pool.shutdown(wait=False)
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        kind = reply.get("type") if isinstance(reply, dict) else type(reply).__name__
        raise SpacevalError(f"answers as a Dask {kind}, not a scheduler: give the scheduler's address "
                            "(`dask scheduler` prints it)", where=address)
    return reply


def connect(address: str, timeout_s: float | None = None) -> Any:
    """A :class:`distributed.Client` of the scheduler at ``address``, after :func:`probe` (within ``timeout_s``,
    default :data:`CONNECT_TIMEOUT_S`); checks the scheduler and the workers connected now
    (:func:`check_cluster`) and says how many workers there are."""
    from distributed import Client

    timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else float(timeout_s)
    reply = probe(address, timeout_s)
    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError) as exc:  # gone between the probe and now
        raise SpacevalError(f"cannot reach the Dask scheduler ({_one_line(exc)})", where=address) from None
    try:
        check_cluster(client, address)
    except BaseException:
        client.close()
        raise
    n = int(reply.get("n_workers", 0))
    if n:
        logger.info("scheduler %s: %d workers, %d threads", address, n, int(reply.get("total_threads", 0)))
    else:
        logger.info("scheduler %s: no worker connected yet (the runs wait for one: %s)", address,
                    _HOW_TO_START.format(address))
    return client


def check_cluster(client: Any, where: str) -> None:
    """Refuse (one line) if the scheduler or a connected worker runs another spaceval than this process, or
    cannot import it: the workers fly the runs, and the scheduler unpickles the tasks (Dask's scheduler
    deserialises the task graph, so it needs the packages of the objects in it)."""
    mine = code_identity()
    try:
        ident: Any = client.run_on_scheduler(worker_identity)
    except (ImportError, AttributeError) as exc:  # raised on the scheduler, unpickling the function
        ident = exc
    answers = {"the scheduler": ident, **{f"worker {a}": i for a, i in
                                         sorted(client.run(worker_identity, on_error="return").items())}}
    for who, ident in answers.items():
        if isinstance(ident, BaseException):
            raise SpacevalError(f"{who} cannot run spaceval ({_one_line(ident)}): install this spaceval "
                                f"({_describe(mine)}) where the scheduler and every worker run", where=where)
        if tuple(ident) != mine:
            raise SpacevalError(f"{who} runs {_describe(ident)}, this command {_describe(mine)}: install the same "
                                "spaceval where the scheduler and every worker run (a campaign's rows come from "
                                "one code)", where=where)


def close(client: Any, cluster: Any = None) -> None:
    """Close the client (and the LocalCluster). Dask's client logs its reconnection to a lost scheduler, which
    closing cancels, as an ERROR with a traceback: silenced while it closes (the campaign has said what
    happened, in one line)."""
    lg = logging.getLogger("distributed.client")
    level = lg.level
    lg.setLevel(logging.CRITICAL)
    try:
        if client is not None:
            client.close()
    finally:
        lg.setLevel(level)
        if cluster is not None:
            cluster.close()


def local_cluster(workers: int, processes: bool, dashboard: str | None) -> tuple[Any, Any]:
    """(a LocalCluster of ``workers`` processes — threads unless ``processes`` — with one thread each, its
    client). The scheduler's HTTP server listens on a free port and serves no dashboard unless ``dashboard`` (an
    address such as ``:8787``) asks for one: Dask's default port 8787 is often taken by another cluster."""
    from distributed import Client, LocalCluster

    extra: dict[str, Any] = {"dashboard_address": dashboard} if dashboard else {
        "dashboard_address": ":0", "scheduler_kwargs": {"dashboard": False}}
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                               silence_logs=logging.ERROR, **extra)
    except (OSError, RuntimeError, ValueError) as exc:  # e.g. the dashboard's address cannot be bound or resolved
        raise SpacevalError(f"cannot start the local Dask cluster ({exc})", where=dashboard or "workers") from None
    if dashboard:
        logger.info("dashboard %s", cluster.dashboard_link)
    return cluster, Client(cluster)


class WorkerWatch:
    """Looks at the number of connected workers while no result comes (every couple of seconds): with none, says
    so once and, after ``wait_s`` seconds without any, stops the campaign (:class:`SpacevalError`)."""

    def __init__(self, client: Any, where: str, wait_s: float | None = None) -> None:
        self.client, self.where = client, where
        self.wait_s = WORKER_WAIT_S if wait_s is None else float(wait_s)
        self._looked = -float("inf")
        self._none_since: float | None = None

    def check(self) -> None:
        now = time.monotonic()
        if now - self._looked < _WATCH_PERIOD_S:
            return
        self._looked = now
        try:
            n = int(self.client.scheduler_info(n_workers=0).get("n_workers", 0))
        except OSError as exc:
            raise SpacevalError(f"lost the Dask scheduler ({_one_line(exc)})", where=self.where) from None
        if n:
            if self._none_since is not None:
                logger.info("%d Dask workers connected: the runs go on", n)
            self._none_since = None
            return
        if self._none_since is None:
            self._none_since = now
            logger.warning("no Dask worker is connected to %s: waiting up to %g s for one; %s", self.where,
                           self.wait_s, _HOW_TO_START.format(self.where))
        elif now - self._none_since > self.wait_s:
            raise SpacevalError(f"no Dask worker connected within {self.wait_s:g} s: "
                                f"{_HOW_TO_START.format(self.where)}", where=self.where)


def _hold(value: Any) -> Any:
    return value


def ship(client: Any, ctx: Any, key: str, watch: WorkerWatch) -> Any:
    """``ctx`` on the cluster as the result of a task (recomputable; module docstring), copied to every worker
    connected once it exists (a small campaign's tasks go where their input is); waits for a worker with
    ``watch``. Returns its future, which every task takes as its first argument."""
    fut = client.submit(_hold, ctx, key=key, pure=False)
    while not fut.done():
        watch.check()
        time.sleep(0.1)
    if fut.status != "finished":
        why = _one_line(fut.exception()) if fut.status == "error" else fut.status
        raise SpacevalError(f"the cluster could not hold the campaign's context ({why})", where=watch.where)
    try:
        client.replicate([fut])
    except (OSError, TimeoutError) as exc:  # a worker left meanwhile: the others fetch it when they need it
        logger.warning("could not copy the campaign's context to every worker (%s): they fetch it when needed", exc)
    return fut


def on_worker(fn: Callable[..., Any], expected: tuple[str, str] | None, tag: bool, ctx: Any, index: int,
              *args: Any) -> Any:
    """The task: ``fn(ctx, index, *args)`` after checking that this worker runs ``expected`` (see
    :func:`code_identity`; None: not checked, a LocalCluster); with ``tag`` the result (a row) records the
    worker's address in ``worker``."""
    if expected is not None and code_identity() != tuple(expected):
        from distributed import get_worker

        raise WorkerMismatch(f"worker {get_worker().address} runs {_describe(code_identity())}, this command "
                             f"{_describe(expected)}: install the same spaceval where the scheduler and every "
                             "worker run (a campaign's rows come from one code)")
    out = fn(ctx, index, *args)
    if tag:
        from distributed import get_worker

        out["worker"] = get_worker().address
    return out


def as_they_finish(client: Any, fn: Callable[..., Any], shipped: Any, indices: list[int], key: str,
                   watch: WorkerWatch, *args: Any, expected: tuple[str, str] | None = None, tag: bool = False
                   ) -> Iterator[tuple[int, Any, BaseException | None]]:
    """Submit ``fn(shipped, i, *args)`` (through :func:`on_worker`) for every run index ``i`` (task key
    ``{key}-{i}``) and yield ``(i, result, None)``, or ``(i, None, exception)`` if the task raised (e.g.
    KilledWorker: it killed every worker that tried it), as the tasks finish; each future is released once its
    result is taken. A worker of another spaceval, or a run the cluster dropped (cancelled, the scheduler lost),
    raises :class:`SpacevalError`."""
    from distributed import as_completed

    futures = [client.submit(on_worker, fn, expected, tag, shipped, i, *args, key=f"{key}-{i}", pure=False)
               for i in indices]
    index_of = {f.key: i for f, i in zip(futures, indices, strict=True)}
    done = as_completed(futures)
    while not done.is_empty():
        if not done.has_ready():
            watch.check()
            time.sleep(0.05)
            continue
        fut = next(done)
        i = index_of[fut.key]
        if fut.status == "error":  # the task raised
            out, err = None, fut.exception()
            if isinstance(err, WorkerMismatch):
                raise SpacevalError(str(err), where=watch.where)
        else:
            try:
                out, err = fut.result(), None
            except (CancelledError, OSError, TimeoutError) as exc:  # the cluster, not the run: no row is written
                raise SpacevalError(f"the Dask cluster dropped run {i} ({_one_line(exc)})", where=watch.where) from None
        fut.release()
        yield i, out, err
