"""Sweeps on a Dask cluster: same rows as in-process, nothing lost when a worker dies or the sweep is interrupted."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")  # the test extra installs it; skip only where it cannot be

from wtrace import bench  # noqa: E402
from wtrace.bench.rows import is_timing, read_rows  # noqa: E402
from wtrace.bench.runner import run_plan, task_overhead  # noqa: E402
from wtrace.bench.sweeps import cross_product  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
CFG = dict(orders=["hilbert", "scanline"], opts=["none", "all"], sizes=[16], threads=[1], repeat=1)


def plan(peers: bool = False):
    return cross_product("custom", {**CFG, "peers": peers}, scenes=["bunny", "office"])


def reproducible(rows: list[dict]) -> list[dict]:
    """The columns that must not depend on where or when a row was measured."""
    return [{k: v for k, v in r.items() if not is_timing(k)} for r in rows]


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return run_plan(plan(peers=True), out / "results.csv", progress=False)


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as c:
        yield c


def test_two_worker_sweep_equals_the_serial_sweep(serial, tmp_path):
    rows = bench.run_sweep(["bunny", "office"], CFG["orders"], CFG["opts"], CFG["sizes"], [1], 1, tmp_path,
                           progress=False, peers=True, workers=2)
    assert [r["row_key"] for r in rows] == [r["row_key"] for r in serial]
    assert reproducible(rows) == reproducible(serial)
    assert any(k.startswith("embree_primary") for k in reproducible(rows)[0])  # peers compared too
    workers = {r["worker"] for r in rows}
    assert all("@tcp://" in w for w in workers) and len(workers) <= 2
    assert len(read_rows(tmp_path / "results.csv")) == len(serial)
    assert "compared only between rows of the same kind" in (tmp_path / "report.md").read_text()


def test_a_killed_worker_loses_no_row(serial, cluster, tmp_path):
    from distributed import Client

    runs = plan(peers=True)
    with Client(cluster) as client:
        pids = client.run(os.getpid)  # worker address -> pid
    killed, after = [], []

    def kill_the_other_worker(row):
        if killed:
            after.append(row)
            return
        victim = next(addr for addr in pids if not row["worker"].endswith(addr))
        os.kill(pids[victim], signal.SIGKILL)
        killed.append(victim)

    rows = run_plan(runs, tmp_path / "results.csv", scheduler=cluster.scheduler_address, progress=False,
                    on_row=kill_the_other_worker)
    assert killed
    on_disk = read_rows(tmp_path / "results.csv")
    assert sorted(r["row_key"] for r in on_disk) == sorted(r.key for r in runs)  # each row exactly once
    assert reproducible(rows) == reproducible(serial)
    assert after and not any(r["worker"].endswith(killed[0]) for r in after)  # the dead worker's tasks ran elsewhere


def test_interrupted_sweep_resumes_to_the_full_run(serial, tmp_path):
    runs = plan(peers=True)
    seen = []

    def ctrl_c_after_three(row):
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_plan(runs, tmp_path / "results.csv", progress=False, on_row=ctrl_c_after_three)
    partial = read_rows(tmp_path / "results.csv")
    assert [r["row_key"] for r in partial] == [r.key for r in runs[:3]]  # a valid file, complete rows
    rows = run_plan(runs, tmp_path / "results.csv", progress=False, resume=True)
    on_disk = read_rows(tmp_path / "results.csv")
    assert sorted(r["row_key"] for r in on_disk) == sorted(r.key for r in runs)  # no duplicates
    assert reproducible(rows) == reproducible(serial)
    assert rows[:3] == partial  # resumed rows are kept, not measured again


@pytest.mark.slow
def test_ctrl_c_on_the_cli_then_resume_on_two_workers(tmp_path):
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "wtrace", "bench", "--scenes", "bunny", "--sizes", "24", "--orders", "hilbert",
            "scanline", "morton", "--opts", "none", "pet", "occ", "all", "--repeat", "2", "--out", str(out),
            "--no-progress"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    csv_path = out / "results.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (csv_path.exists() and len(csv_path.read_text().splitlines()) >= 3):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    message = [line for line in err.splitlines() if "wtrace bench" in line]
    assert len(message) == 1 and "interrupted" in message[0] and "--resume" in message[0], err
    partial = read_rows(csv_path)
    assert 2 <= len(partial) < 12
    done = subprocess.run(argv + ["--resume", "--workers", "2"], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = read_rows(csv_path)
    assert len(rows) == 12 == len({r["row_key"] for r in rows})
    assert rows[: len(partial)] == partial
    assert {r["worker"] for r in rows[len(partial):]} != {"local"}
    assert len({r["sweep_id"] for r in rows}) == 1


def test_unreachable_scheduler_fails_fast_in_one_line(tmp_path, capsys):
    start = time.monotonic()
    rc = bench.main(["--scenes", "bunny", "--sizes", "8", "--out", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9",
                     "--no-progress"])
    elapsed = time.monotonic() - start
    err = capsys.readouterr().err
    assert rc == 2 and elapsed < 15, (rc, elapsed)
    assert err.startswith("wtrace bench: cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'") and err.count("\n") == 1


@pytest.mark.parametrize("argv, message", [
    (["--workers", "0"], "--workers must be >= 1"),
    (["--workers", "-3"], "--workers must be >= 1"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "not both"),
])
def test_bad_worker_options_are_refused(argv, message, tmp_path, capsys):
    assert bench.main(argv + ["--scenes", "bunny", "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "results.csv").exists()
    with pytest.raises(bench.BenchError):
        run_plan(plan(), None, workers=0)


def test_missing_dask_is_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert bench.main(["--workers", "2", "--scenes", "bunny", "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'dask[distributed]'" in err and err.count("\n") == 1, err


def test_empty_task_overhead_is_measured(cluster):
    t = task_overhead(20, workers=None, scheduler=cluster.scheduler_address)
    assert t["tasks"] == 20 and 0 < t["bulk"] < 1 and 0 < t["sequential"] < 1


def test_table1_poses_on_the_cluster_equal_the_serial_study(cluster):
    from wtrace.bench.poses import table1_rows
    from wtrace.study.table1 import table1

    args = dict(scenes=["office", "bunny"], size=16, poses=4, seed=3, progress=False)  # office rejects candidates
    serial = table1(**args)
    rows = table1_rows(**args, scheduler=cluster.scheduler_address)
    assert [r.as_dict() for r in rows] == [r.as_dict() for r in serial]
    assert [r.poses for r in rows] == [r.poses for r in serial] and all(len(r.poses) == 4 for r in rows)
    assert rows[0].rejected_poses > 0 and rows[0].rejected_poses == serial[0].rejected_poses
    assert rows[0].maps["hilbert"].count == serial[0].maps["hilbert"].count


def test_each_variant_is_warmed_on_a_fresh_worker_before_it_is_timed():
    """On a new worker process (nothing loaded yet) no timed render loads a Warp module: each variant is warmed first."""
    import cloudpickle
    import probes
    from distributed import Client, LocalCluster

    cloudpickle.register_pickle_by_value(probes)  # the worker cannot import tests/
    plan = cross_product("custom", dict(orders=["scanline"], opts=["none", "all", "pet+packet"], sizes=[8],
                                        threads=[1], repeat=2), scenes=["bunny"])
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as c, Client(c) as client:
        seen = client.submit(probes.timed_render_probe, plan, pure=False).result(timeout=300)
    assert sum(len(s["loads"]) for s in seen) > 0  # a cold process: the warm-ups did load kernels
    for run, s in zip(plan, seen):
        assert len(s["calls"]) == run.repeat + 1 and s["timed_loads"] == [], (run.key, s)
