"""`spaceval campaign --scheduler` against a real Dask cluster on 127.0.0.1: a `dask scheduler` and `dask worker`
processes started separately with the venv's `dask` command (one thread each, no nanny, no dashboard, free
ports), as on the machines of a real cluster.

* the table equals the LocalCluster's row for row (timing columns excluded), a worst run's report drawn on a worker;
* the command killed while its tasks run, resumed at once on the same cluster: every run once, the finished rows
  untouched;
* a worker SIGKILLed while it runs a task loses and duplicates nothing: every run index once, the rows those of
  the LocalCluster byte for byte, the killed worker's runs redone by the other;
* a scheduler without workers: the command waits, says so, and gives up after its bound; a worker that joins
  later runs the campaign;
* a worker of another spaceval (a copy of the source tree with one file changed) is refused, connected at the
  start or joining later; no row is written;
* an address where no scheduler answers (a refused port, a port that never answers, one that answers HTTP, a
  worker's address) is one error line, within the bound (cluster.CONNECT_TIMEOUT_S).

Kept cheap: the first three share one cluster (its two workers build their controllers once) and fly 6 runs
each; the reference is a LocalCluster of one thread in this process (test_campaign.py shows it gives the table of
the default 2-process LocalCluster). Every process is started in its own session and killed with its group at
the end of its test (or of the module), whatever happened.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import spaceval
from spaceval.campaign import cluster
from spaceval.campaign.driver import run_campaign
from spaceval.campaign.execute import TIMING_COLUMNS
from spaceval.campaign.sampling import CampaignOptions
from spaceval.campaign.store import read_table
from spaceval.cli import main
from spaceval.errors import SpacevalError

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"
ARGS = ["--preroll", "1", "--seed", "3"]
RUNS = 6  # a few more than the 2 workers' first rounds: a kill always finds runs still to fly
DASK = Path(sys.executable).with_name("dask")  # the venv's `dask` command
SRC = Path(spaceval.__file__).resolve().parents[1]  # where this spaceval is imported from
DEADLINE_S = 300.0  # no step of these tests waits longer (a loaded machine is slow, not stuck)
COMMAND = [sys.executable, "-c", "import sys; from spaceval.cli import main; sys.exit(main(sys.argv[1:]))"]


def _comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS}


def _row_files(out: Path) -> dict[str, str]:
    """Every row file of a campaign directory: name -> its JSON text without the timing columns (the rest
    exactly as the command wrote it: same keys, same order, same number tokens)."""
    out_rows = {}
    for p in sorted((out / "runs").glob("run-*.json")):
        row = json.loads(p.read_text(encoding="utf-8"))
        assert p.name == f"run-{row['index']:06d}.json"
        out_rows[p.name] = json.dumps(_comparable(row), allow_nan=True)
    return out_rows


def _worker_of(out: Path) -> dict[int, str]:
    return {json.loads(p.read_text())["index"]: json.loads(p.read_text())["worker"]
            for p in (out / "runs").glob("run-*.json")}


def _env(pythonpath: Path = SRC) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), *filter(None, [os.environ.get("PYTHONPATH")])])
    return env


def _until(what: str, cond, watched=(), period: float = 0.05):
    """Poll ``cond()`` until it is truthy (returned); fail naming ``what`` if something in ``watched`` (processes,
    :class:`Background` threads) ended or the deadline passed."""
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:
        if (got := cond()):
            return got
        for p in watched:
            assert p.poll() is None, f"{what}: {p.args[:4]} ended with {p.returncode}"
        time.sleep(period)
    raise AssertionError(f"{what}: not within {DEADLINE_S:g} s")


class Background(threading.Thread):
    """``fn(*args, **kwargs)`` in a thread of this process (a campaign run through the API, as the command runs
    it, without a new interpreter's start); :meth:`outcome` is (result, exception)."""

    def __init__(self, fn, *args, **kwargs) -> None:
        super().__init__(daemon=True)
        self.args, self.returncode = (fn.__name__,), None
        self._call = (fn, args, kwargs)
        self.result = self.error = None
        self.start()

    def run(self) -> None:
        fn, args, kwargs = self._call
        try:
            self.result = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001  (handed to the test by outcome())
            self.error = exc
        self.returncode = 0 if self.error is None else 1

    def poll(self):
        return None if self.is_alive() else self.returncode

    def outcome(self):
        self.join(timeout=DEADLINE_S)
        assert not self.is_alive(), f"{self.args[0]}: still running after {DEADLINE_S:g} s"
        return self.result, self.error


def _seeded(reference: Path, out: Path) -> Path:
    """A campaign directory holding the reference campaign's manifest and plan but no row (as if its rows were
    deleted): the command resumes it without planning. The same campaign: the rows must be the reference's."""
    out.mkdir()
    for name in ("campaign.json", ".spaceval"):
        shutil.copy2(reference / name, out / name)
    shutil.copytree(reference / "plan", out / "plan")
    return out


class Dask:
    """Scheduler and workers of the `dask` CLI on 127.0.0.1, each in its own session (killed with its group)."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[subprocess.Popen] = []
        self.monitor = None

    def _start(self, name: str, args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen:
        log = open(self.tmp / f"{name}.log", "wb")  # noqa: SIM115  (closed by the process's end)
        p = subprocess.Popen([str(DASK), *args], cwd=self.tmp, env=env or _env(), stdin=subprocess.DEVNULL,
                             stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        self.procs.append(p)
        return p

    def scheduler(self, name: str = "scheduler", pythonpath: Path = SRC) -> str:
        sfile = self.tmp / f"{name}.json"
        p = self._start(name, ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sfile)], _env(pythonpath))
        return _until("the scheduler's address", lambda: sfile.is_file() and json.loads(sfile.read_text() or "{}")
                      .get("address"), [p])

    def worker(self, address: str, name: str, pythonpath: Path = SRC) -> subprocess.Popen:
        d = self.tmp / name
        d.mkdir()
        return self._start(name, ["worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                                  "--no-dashboard", "--name", name, "--local-directory", str(d)], _env(pythonpath))

    def client(self, address: str):
        from distributed import Client

        if self.monitor is None:
            self.monitor = Client(address, timeout="30s", set_as_default=False)
        return self.monitor

    def names(self, address: str) -> dict[str, str]:
        """{name: address} of the workers connected now."""
        info = self.client(address).scheduler_info(n_workers=-1)["workers"]
        return {str(w["name"]): a for a, w in info.items()}

    def workers(self, address: str, n: int) -> dict[str, str]:
        """Wait for ``n`` workers; {name: address}."""
        self.client(address).wait_for_workers(n, timeout=DEADLINE_S)
        return self.names(address)

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")[-3000:]

    def close(self) -> None:
        if self.monitor is not None:
            self.monitor.close()
        for p in reversed(self.procs):
            kill(p)


def kill(p: subprocess.Popen, sig: int = signal.SIGKILL) -> None:
    if p.poll() is None:
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass
    p.wait(timeout=60)


@pytest.fixture
def dask(tmp_path: Path):
    d = Dask(tmp_path)
    try:
        yield d
    finally:
        d.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The campaign on a LocalCluster (one worker thread in this process)."""
    out = tmp_path_factory.mktemp("campaign_cluster") / "local"
    run_campaign(SMALL, out, RUNS, CampaignOptions(seed=3, preroll_s=1.0), workers=1, worst=0, processes=False)
    return out


class Shared:
    """One scheduler and two workers for the tests that need a working cluster; a worker a test killed is
    started again (named anew) by :meth:`two_workers`."""

    def __init__(self, dask: Dask) -> None:
        self.dask = dask
        self.address = dask.scheduler()
        self.workers: dict[str, subprocess.Popen] = {}
        self._n = 0

    def two_workers(self) -> dict[str, str]:
        """{name: address} of two live workers (started if needed)."""
        self.workers = {n: p for n, p in self.workers.items() if p.poll() is None}
        while len(self.workers) < 2:
            name = f"w{self._n}"
            self._n += 1
            self.workers[name] = self.dask.worker(self.address, name)
        def connected() -> dict[str, str] | None:
            now = self.dask.names(self.address)
            return now if set(now) == set(self.workers) else None

        return _until("two workers", connected, list(self.workers.values()))


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    d = Dask(tmp_path_factory.mktemp("shared_cluster"))
    try:
        yield Shared(d)
    finally:
        d.close()


def _command(out: Path, address: str, runs: int = RUNS) -> subprocess.Popen:
    return subprocess.Popen([*COMMAND, "campaign", str(SMALL), "--runs", str(runs), "--scheduler", address, "-o",
                             str(out), "--worst", "0", "--quiet", *ARGS], cwd=out.parent, env=_env(),
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


class Stderr:
    """A process's standard error, read as it comes (a thread)."""

    def __init__(self, p: subprocess.Popen) -> None:
        self.text = ""
        self._t = threading.Thread(target=self._read, args=(p,), daemon=True)
        self._t.start()

    def _read(self, p: subprocess.Popen) -> None:
        for line in iter(p.stderr.readline, b""):
            self.text += line.decode(errors="replace")

    def done(self) -> str:
        self._t.join(timeout=60)
        return self.text


def test_the_cluster_gives_the_local_clusters_table(shared: Shared, reference: Path, tmp_path: Path,
                                                   capsys) -> None:
    names = shared.two_workers()
    address = shared.address
    # the workers import this spaceval (the venv's, from the same source tree)
    found = shared.dask.client(address).run(importlib.util.find_spec, "spaceval")
    assert {spec.origin for spec in found.values()} == {importlib.util.find_spec("spaceval").origin}
    out = tmp_path / "on_cluster"
    assert main(["campaign", str(SMALL), "--runs", str(RUNS), "--scheduler", address, "-o", str(out), "--worst",
                 "1", "--quiet", *ARGS]) == 0, capsys.readouterr().err
    rows, ref = read_table(out / "runs.parquet"), read_table(reference / "runs.parquet")
    assert [r["index"] for r in rows] == list(range(RUNS))
    assert [_comparable(r) for r in rows] == [_comparable(r) for r in ref]
    assert _row_files(out) == _row_files(reference)
    assert set(_worker_of(out).values()) == set(names.values())  # each row names its worker: both flew
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] == RUNS and s["failed"] == 0
    w = s["worst_runs"][0]
    assert w["report"] == f"worst/{w['index']}/index.html" and (out / w["report"]).is_file()  # drawn on a worker
    # a worker's address is not a scheduler's
    with pytest.raises(SpacevalError, match="answers as a Dask Worker, not a scheduler"):
        cluster.probe(names[min(names)], timeout_s=5)


def test_the_command_killed_and_resumed_on_the_same_cluster(shared: Shared, reference: Path,
                                                            tmp_path: Path, capsys) -> None:
    """kill -9 of the command while its tasks run: the scheduler forgets them; the same command, started at once
    (here in this process) against the same workers, which may still be flying the old tasks, writes every
    missing row once."""
    shared.two_workers()
    out = _seeded(reference, tmp_path / "resumed")
    cmd = _command(out, shared.address)
    try:
        _until("the first row", lambda: (out / "runs").is_dir() and any((out / "runs").glob("run-*.json")), [cmd])
    finally:
        kill(cmd)
    raw = {p.name: p.read_bytes() for p in (out / "runs").glob("run-*.json")}
    assert 0 < len(raw) < RUNS and not (out / "runs.parquet").exists()
    assert main(["campaign", str(SMALL), "--runs", str(RUNS), "--scheduler", shared.address, "-o", str(out),
                 "--worst", "0", "--quiet", *ARGS]) == 0, capsys.readouterr().err
    assert [r["index"] for r in read_table(out / "runs.parquet")] == list(range(RUNS))
    assert _row_files(out) == _row_files(reference)
    assert all((out / "runs" / n).read_bytes() == b for n, b in raw.items())  # the finished rows untouched


def test_a_worker_killed_mid_campaign_loses_and_duplicates_nothing(shared: Shared, reference: Path,
                                                                   tmp_path: Path) -> None:
    names = shared.two_workers()
    by_address = {a: n for n, a in names.items()}
    out = _seeded(reference, tmp_path / "killed")
    campaign = Background(run_campaign, SMALL, out, RUNS, CampaignOptions(seed=3, preroll_s=1.0),
                          scheduler=shared.address, worst=0)

    def victim_busy():
        """(a worker that has written a row, the runs the scheduler has it processing that have no row yet, the
        rows so far) once there is such a worker: it is flying one of those runs (one thread, busy while it has
        work)."""
        done = _worker_of(out)
        processing = shared.dask.client(shared.address).processing(workers=sorted(set(done.values())))
        for victim, keys in sorted(processing.items()):
            running = {int(str(k).rsplit("-", 1)[1]) for k in keys if str(k).startswith("spaceval-run-")}
            if running - set(done):
                return victim, running - set(done), done
        return None

    victim, in_flight, before = _until("a worker flying its second run", victim_busy, [campaign])
    kill(shared.workers[by_address[victim]])  # SIGKILL of the worker process
    kept = _row_files(out)  # the rows written before the kill
    summary, error = campaign.outcome()
    assert error is None, error
    rows = read_table(out / "runs.parquet")
    assert [r["index"] for r in rows] == list(range(RUNS))  # every run once
    assert sorted(p.name for p in (out / "runs").iterdir()) == [f"run-{i:06d}.json" for i in range(RUNS)]
    assert _row_files(out) == _row_files(reference)  # byte for byte, timing columns aside
    assert all(_row_files(out)[k] == v for k, v in kept.items())
    by = _worker_of(out)
    survivor = next(a for a in names.values() if a != victim)
    assert {i for i, w in before.items() if w == victim} <= {i for i, w in by.items() if w == victim}  # kept
    assert {i for i in in_flight if by[i] == survivor}, (in_flight, by)  # its run in flight flown by the other
    assert set(by.values()) == {victim, survivor}
    assert (summary["completed"], summary["failed"]) == (RUNS, 0)


def test_when_every_worker_holding_the_context_died_a_new_one_gets_it(dask: Dask, reference: Path,
                                                                     tmp_path: Path) -> None:
    """The one worker dies while it flies run 1; it held the campaign's context (nobody else did). A worker that
    joins then computes the context again and flies the rest: no run is lost or recorded as failed (a scattered
    context would have been lost with its holder, and the runs waiting on it cancelled)."""
    address = dask.scheduler()
    first = dask.worker(address, "first")
    dask.workers(address, 1)
    out = _seeded(reference, tmp_path / "replaced")
    campaign = Background(run_campaign, SMALL, out, 3, CampaignOptions(seed=3, preroll_s=1.0), scheduler=address,
                          worst=0)
    _until("the first row", lambda: _worker_of(out), [campaign])
    kill(first)
    dask.worker(address, "second")
    summary, error = campaign.outcome()
    assert error is None, error
    assert (summary["completed"], summary["failed"]) == (3, 0)
    ref = _row_files(reference)
    assert _row_files(out) == {f"run-{i:06d}.json": ref[f"run-{i:06d}.json"] for i in range(3)}
    by = _worker_of(out)
    assert by[0] != dask.names(address)["second"] and by[2] == dask.names(address)["second"]


def test_a_lost_scheduler_stops_the_command_with_one_line(dask: Dask, reference: Path, tmp_path: Path) -> None:
    """The scheduler killed while runs are in flight: exit code 2, the error and the resume note, no traceback
    (Dask's client logs its cancelled reconnection as one), no row for the dropped runs; the rows before kept."""
    address = dask.scheduler()
    dask.worker(address, "w0")
    dask.workers(address, 1)
    dask.monitor.close()
    dask.monitor = None
    out = _seeded(reference, tmp_path / "lost")
    cmd = _command(out, address)
    err = Stderr(cmd)
    try:
        _until("the first row", lambda: _worker_of(out), [cmd])
        kill(dask.procs[0])  # the scheduler
        assert cmd.wait(timeout=DEADLINE_S) == 2
    finally:
        kill(cmd)
    lines = err.done().splitlines()
    assert lines[0].startswith(f"spaceval: error: {address}: the Dask cluster dropped run "), lines
    assert "scheduler-connection-lost" in lines[0]
    assert lines[1:] == [f"spaceval: note: {out}: the results finished so far are kept; run the same command "
                         "again to resume"]
    ref = _row_files(reference)
    rows = _row_files(out)
    assert 0 < len(rows) < RUNS and all(ref[k] == v for k, v in rows.items())  # only finished runs, as flown


def test_without_workers_the_command_waits_says_so_and_is_bounded(dask: Dask, reference: Path,
                                                                 tmp_path: Path, caplog) -> None:
    address = dask.scheduler()
    out = _seeded(reference, tmp_path / "waiting")
    opts = CampaignOptions(seed=3, preroll_s=1.0)
    # bounded: no worker in 2 s -> one clear error, no row
    with pytest.raises(SpacevalError, match=r"no Dask worker connected within 2 s.*dask worker tcp://127\.0\.0\.1"):
        run_campaign(SMALL, out, 1, opts, scheduler=address, worst=0, worker_wait_s=2.0)
    assert "no Dask worker is connected" in caplog.text and not list((out / "runs").glob("*.json"))
    caplog.clear()
    # with the default bound it waits, says so; a worker that joins then runs the campaign
    campaign = Background(run_campaign, SMALL, out, 1, opts, scheduler=address, worst=0)
    _until("the waiting message", lambda: "no Dask worker is connected" in caplog.text, [campaign])
    assert f"waiting up to {cluster.WORKER_WAIT_S:g} s" in caplog.text
    dask.worker(address, "late")
    summary, error = campaign.outcome()
    assert error is None, error
    assert summary["completed"] == 1
    assert _row_files(out) == {"run-000000.json": _row_files(reference)["run-000000.json"]}


def _other_spaceval(tmp: Path) -> Path:
    """A copy of this spaceval's source tree with one file changed (another checkout's code)."""
    root = tmp / "other_checkout"
    shutil.copytree(SRC / "spaceval", root / "spaceval", ignore=shutil.ignore_patterns("__pycache__"))
    with open(root / "spaceval" / "campaign" / "sampling.py", "a", encoding="utf-8") as f:
        f.write("\n# edited in another checkout\n")
    return root


def _refused(address: str, out: Path, capsys) -> str:
    """The command against ``address``: exit code 2 with one error line, before any work (no directory)."""
    assert main(["campaign", str(SMALL), "--runs", "2", "--scheduler", address, "-o", str(out), "--worst", "0",
                 "--quiet", *ARGS]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"spaceval: error: {address}: ") and "Traceback" not in err
    assert not out.exists()
    return err


def test_a_scheduler_or_worker_of_another_spaceval_is_refused(dask: Dask, tmp_path: Path, capsys) -> None:
    """Refused before the directory is made or the mission planned: a worker of another checkout, a scheduler of
    another checkout, a scheduler that cannot import spaceval (it unpickles the tasks)."""
    other = _other_spaceval(tmp_path)
    mine = f"this command spaceval {spaceval.__version__}, code {cluster.code_identity()[1][:12]}"
    address = dask.scheduler()
    dask.worker(address, "other", pythonpath=other)
    dask.workers(address, 1)
    origin = {s.origin for s in dask.client(address).run(importlib.util.find_spec, "spaceval").values()}
    assert origin == {str(other / "spaceval" / "__init__.py")}
    err = _refused(address, tmp_path / "refused", capsys)
    assert f"worker {dask.names(address)['other']} runs spaceval {spaceval.__version__}, code " in err
    assert mine in err and "install the same spaceval where the scheduler and every worker run" in err
    err = _refused(dask.scheduler("other_scheduler", pythonpath=other), tmp_path / "refused2", capsys)
    assert f"the scheduler runs spaceval {spaceval.__version__}, code " in err and mine in err
    blocker = tmp_path / "without_spaceval"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text(  # an environment where spaceval cannot be imported
        "import sys\n\nclass _NoSpaceval:\n    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'spaceval':\n            raise ModuleNotFoundError(\"No module named 'spaceval'\")\n"
        "\nsys.meta_path.insert(0, _NoSpaceval())\n")
    err = _refused(dask.scheduler("bare_scheduler", pythonpath=blocker), tmp_path / "refused3", capsys)
    assert "the scheduler cannot run spaceval (ModuleNotFoundError: No module named 'spaceval')" in err


def test_a_worker_of_another_spaceval_joining_later_stops_the_campaign(dask: Dask, reference: Path,
                                                                      tmp_path: Path, caplog) -> None:
    other = _other_spaceval(tmp_path)
    address = dask.scheduler()
    out = _seeded(reference, tmp_path / "joined")
    campaign = Background(run_campaign, SMALL, out, 2, CampaignOptions(seed=3, preroll_s=1.0), scheduler=address,
                          worst=0)
    _until("the waiting message", lambda: "no Dask worker is connected" in caplog.text, [campaign])
    dask.worker(address, "other", pythonpath=other)
    _, error = campaign.outcome()
    assert isinstance(error, SpacevalError), error
    assert "install the same spaceval where the scheduler and every worker run" in str(error)
    assert f"worker {dask.names(address)['other']} runs spaceval" in str(error)
    assert not list((out / "runs").glob("*.json"))  # no row of the other code


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_is_one_line_within_the_bound(tmp_path: Path, capsys, monkeypatch) -> None:
    out = tmp_path / "nowhere"
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there: refused until the bound
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2.0)  # the command's bound (10 s), shortened here
    assert main(["campaign", str(SMALL), "--runs", "2", "--scheduler", address, "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"spaceval: error: {address}: cannot reach the Dask scheduler within 2 s")
    assert err.count("\n") == 1 and not out.exists()
    # a port that accepts and never answers (Dask's own handshake would wait for ever), and one that answers HTTP
    with socket.socket() as silent, socket.socket() as http:
        for s in (silent, http):
            s.bind(("127.0.0.1", 0))
            s.listen(8)

        def answer_http() -> None:
            while True:
                try:
                    conn, _ = http.accept()
                except OSError:  # closed at the end of the test
                    return
                with conn:
                    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")

        threading.Thread(target=answer_http, daemon=True).start()
        with pytest.raises(SpacevalError, match="no Dask scheduler answered within 1 s"):
            cluster.probe(f"tcp://127.0.0.1:{silent.getsockname()[1]}", timeout_s=1.0)
        with pytest.raises(SpacevalError, match="does not answer as a Dask scheduler|cannot reach"):
            cluster.probe(f"tcp://127.0.0.1:{http.getsockname()[1]}", timeout_s=1.0)
