"""The Dask backends of ``baliza sweep`` and ``baliza certify`` on a real cluster.

A ``dask scheduler`` and two ``dask worker`` processes (the venv's ``dask`` command,
one thread each, no nanny, no dashboard) run on 127.0.0.1 in a temporary directory
without ``PYTHONPATH``: the workers import ``baliza`` from the installed package, not
from the repository's working directory. Each command runs through the CLI against the
scheduler's address and must give what the local backend gives; the scheduler's task
stream shows that the chunks ran on the two worker processes.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

import baliza
from baliza.main import main
from baliza.verify.sweep.grid import read_csv

distributed = pytest.importorskip(
    "distributed", reason="the dask backend needs distributed: pip install 'baliza[dask]'")

DASK = Path(sys.executable).parent / "dask"
START_TIMEOUT = 60.0  # [s] scheduler up and both workers registered
STOP_TIMEOUT = 10.0  # [s] after SIGTERM, before SIGKILL


@dataclass
class Cluster:
    """A running scheduler and its two workers, and a client of the test's own."""

    address: str
    client: Any
    workers: dict[str, int]  # worker address -> pid of its process
    directory: Path
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def tasks_since(self, t0: float) -> list[dict[str, Any]]:
        """The scheduler's task-stream records of the tasks that finished after ``t0``."""
        return list(self.client.get_task_stream(start=t0))

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}"
                         for p in sorted(self.directory.glob("*.log")))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    """SIGTERM to each process still running, then SIGKILL to any that outlives the
    timeout; every process is waited for (no zombies)."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    assert DASK.is_file(), f"no dask command next to {sys.executable}"
    here = tmp_path_factory.mktemp("dask-cluster")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    address = f"tcp://127.0.0.1:{_free_port()}"
    workers: list[subprocess.Popen[bytes]] = []
    scheduler: subprocess.Popen[bytes] | None = None
    client: Any = None

    def spawn(name: str, *argv: str) -> subprocess.Popen[bytes]:
        with open(here / f"{name}.log", "wb") as log:  # the child keeps its own descriptor
            return subprocess.Popen([str(DASK), *argv], cwd=here, env=env, stdout=log,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    try:
        scheduler = spawn("scheduler", "scheduler", "--host", "127.0.0.1", "--port",
                          address.rsplit(":", 1)[1], "--no-dashboard")
        for i in range(2):
            workers.append(spawn(f"worker{i}", "worker", address, "--host", "127.0.0.1",
                                 "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                 "--name", f"w{i}", "--local-directory", str(here / f"w{i}")))
        c = Cluster(address, None, {}, here, [*workers, scheduler])
        try:
            client = distributed.Client(address, timeout=f"{START_TIMEOUT}s")
            client.wait_for_workers(2, timeout=START_TIMEOUT)
        except Exception as exc:
            pytest.fail(f"the cluster did not start: {exc!r}\n{c.logs()}")
        c.client = client
        c.workers = client.run(os.getpid)
        assert sorted(c.workers.values()) == sorted(p.pid for p in workers), c.workers
        client.get_task_stream(start=0, stop=0)  # installs the scheduler's task-stream plugin
        yield c
    finally:
        if client is not None:  # close the client first: no warnings from a dying scheduler
            client.close()
        _stop(workers)
        if scheduler is not None:
            _stop([scheduler])


def test_workers_import_the_installed_package(cluster: Cluster) -> None:
    """The workers run in the temporary directory and import this very ``baliza``."""

    def where() -> tuple[str, str]:  # a local function: cloudpickle ships it by value
        import os

        import baliza

        return os.getcwd(), os.path.realpath(baliza.__file__)

    seen = cluster.client.run(where)
    assert set(seen) == set(cluster.workers)
    mine = os.path.realpath(baliza.__file__)
    for cwd, file in seen.values():
        assert Path(cwd).resolve() == cluster.directory.resolve()
        assert file == mine


def _ran_on_the_cluster(cluster: Cluster, t0: float, function: str, n: int) -> None:
    tasks = [t for t in cluster.tasks_since(t0) if str(t["key"]).startswith(f"{function}-")]
    assert len(tasks) == n, tasks
    assert {t["worker"] for t in tasks} <= set(cluster.workers), tasks
    assert all(t.get("status", "OK") == "OK" for t in tasks), tasks


SWEEP = ["sweep", "paper", "--d", "45:90:2", "--p", "700:900:2", "--chunk", "1", "--quiet"]


def test_sweep_on_the_cluster_matches_local(cluster: Cluster, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    local_csv, dask_csv = tmp_path / "local.csv", tmp_path / "dask.csv"
    assert main([*SWEEP, "--workers", "1", "--out", str(local_csv)]) == 0
    local_out = capsys.readouterr().out
    t0 = time.time()
    assert main([*SWEEP, "--workers", "2", "--backend", "dask", "--scheduler", cluster.address,
                 "--out", str(dask_csv)]) == 0
    dask_out = capsys.readouterr().out
    _ran_on_the_cluster(cluster, t0, "run_chunk", 4)  # --chunk 1: one task per cell

    local, dask = read_csv(local_csv), read_csv(dask_csv)

    def grid_order(r: dict[str, Any]) -> tuple[float, float]:  # d-major, both ranges ascend
        return float(r["d"]), float(r["p"])

    # one process writes the cells in grid order; the cluster writes them as chunks
    # finish (the CSV is appended per chunk), so its rows are compared in grid order
    assert local == sorted(local, key=grid_order) and len(local) == 4
    assert sorted(dask, key=grid_order) == local  # every column: outcome, rates, metrics
    assert {r["outcome"] for r in local} == {"refused", "parked-short"}

    def untimed(text: str) -> str:
        return re.sub(r"run now, [0-9.]+ s", "run now, T s", text.replace(str(tmp_path), ""))

    assert untimed(dask_out.replace("dask.csv", "local.csv")) == untimed(local_out)


def test_sweep_runs_the_clients_table_file(cluster: Cluster, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """A table file named relative to the client's directory (the workers run
    elsewhere), then edited between two sweeps on the same workers: each sweep runs the
    table the client has, as the local backend does."""
    from baliza.rules.loader import bundled_tables

    monkeypatch.chdir(tmp_path)
    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    assert "steer: -atan(l / R)" in text
    table = Path("mine.yaml")
    argv = ["sweep", str(table), "--d", "45:90:2", "--p", "900", "--chunk", "1", "--quiet"]

    def outcomes(out: str, *extra: str) -> list[str]:
        assert main([*argv, *extra, "--out", out]) == 0, capsys.readouterr().err
        return [r["outcome"] for r in sorted(read_csv(out), key=lambda r: float(r["d"]))]

    table.write_text(text, encoding="utf-8")
    dask = ["--backend", "dask", "--scheduler", cluster.address]
    assert outcomes("a.csv", *dask) == ["parked-short"] * 2
    table.write_text(text.replace("steer: -atan(l / R)", "steer: atan(l / R)", 1),
                     encoding="utf-8")  # the first arc steered the wrong way
    assert outcomes("b.csv", *dask) == ["collision"] * 2
    # the local backend in a fresh process: this one has cached the table of the
    # first text under the same name (verify.sweep.grid._table)
    run = subprocess.run([sys.executable, "-m", "baliza", *argv, "--workers", "1", "--out",
                          "c.csv"], capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stderr
    assert [r["outcome"] for r in read_csv("c.csv")] == ["collision"] * 2
    capsys.readouterr()


# two 2 mm cells below the gap that parking needs (the cheapest verdict to prove)
CERTIFY = ["certify", "paper", "--d", "60:64", "--p", "700:702", "--cell", "2",
           "--min-cell", "2", "--scan-phase", "0:0.001", "--workers", "2", "--json"]


def test_certify_on_the_cluster_matches_local(cluster: Cluster,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    # the local backend in a process of its own: its pool forks, and this process runs
    # the threads of the cluster's client
    run = subprocess.run([sys.executable, "-m", "baliza", *CERTIFY], cwd=cluster.directory,
                         capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stderr
    local = json.loads(run.stdout)
    t0 = time.time()
    rc = main([*CERTIFY, "--backend", "dask", "--scheduler", cluster.address])
    dask = json.loads(capsys.readouterr().out)
    assert rc == 0 == dask["exit_code"]
    # 2 cells over --workers 2: one cell per chunk, no cell split
    _ran_on_the_cluster(cluster, t0, "analyse_chunk", 2)
    assert dask["cells_analysed"] == 2 and len(dask["cells"]) == 2
    assert dask["counts"]["refuses"] == 2, dask["counts"]
    del local["seconds"], dask["seconds"]
    assert dask == local  # verdicts, reasons, worst-case metrics, counts, areas


def test_certify_unreachable_scheduler_is_a_usage_error(
        capsys: pytest.CaptureFixture[str]) -> None:
    # a port nobody listens on, given up after --connect-timeout
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.perf_counter()
    assert main([*CERTIFY, "--backend", "dask", "--scheduler", address,
                 "--connect-timeout", "2"]) == 2
    assert time.perf_counter() - t0 < 10.0
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("baliza certify: error: cannot reach the Dask scheduler")
    assert len(captured.err.strip().splitlines()) == 1, captured.err
