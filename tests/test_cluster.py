"""Studies on a Dask cluster: a scheduler and workers started as separate processes on the loopback address.

The results on the cluster are bit-identical to a local run, and a worker killed in the
middle of the run (SIGKILL, no nanny to restart it) loses nothing: its chunk is run again
on the other worker, and the stored results are still identical.
"""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_experiment

DASK = str(Path(sys.executable).with_name("dask"))


class LoopbackCluster:
    """``dask scheduler`` and ``n`` ``dask worker`` processes on 127.0.0.1, each a process of its own."""

    def __init__(self, folder, n_workers=2):
        self.file = folder / "scheduler.json"
        env = {**os.environ, "DASK_DISTRIBUTED__LOGGING__DISTRIBUTED": "error"}
        self.scheduler = subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                           # its HTTP routes listen even without the dashboard: on a free
                                           # port, not 8787, which another test's cluster may hold
                                           "--no-dashboard", "--dashboard-address", "127.0.0.1:0",
                                           "--scheduler-file", str(self.file)],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        deadline = time.time() + 60
        while not self.file.is_file() or not self.file.read_text().strip():
            if time.time() > deadline or self.scheduler.poll() is not None:
                raise RuntimeError("the dask scheduler did not start")
            time.sleep(0.1)
        self.address = json.loads(self.file.read_text())["address"]
        self.workers = [subprocess.Popen([DASK, "worker", self.address, "--nthreads", "1", "--no-nanny",
                                          "--no-dashboard", "--host", "127.0.0.1"],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
                        for _ in range(n_workers)]
        from distributed import Client

        self.client = Client(self.address, timeout=60)
        self.client.wait_for_workers(n_workers, timeout=60)

    def close(self):
        # the scheduler tells its workers to stop and stops itself: no process is left waiting
        # for a scheduler that is gone (a plain SIGTERM each cost 20 s of graceful timeouts)
        try:
            self.client.shutdown()
        except Exception:  # already gone: the loop below stops what is left
            self.client.close()
        for p in self.workers + [self.scheduler]:
            if p.poll() is None:
                p.terminate()
        for p in self.workers + [self.scheduler]:
            try:  # a worker that stays in dask's graceful close after that holds nothing: stop it
                p.wait(timeout=2)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture
def cluster(tmp_path):
    c = LoopbackCluster(tmp_path, n_workers=2)
    yield c
    c.close()


def _assert_identical(a, b):
    assert sorted(a.arrays) == sorted(b.arrays)
    for key in a.arrays:
        np.testing.assert_array_equal(a.arrays[key], b.arrays[key], err_msg=key)


def test_a_run_on_the_cluster_equals_a_local_run(tmp_path, cluster):
    spec = dataclasses.replace(univariate_experiment("E2"), n_vl=200)
    local = run_experiment(spec, 8, seed=[3, 1], results_dir=tmp_path / "local", chunk_size=3, progress=False)
    remote = run_experiment(spec, 8, seed=[3, 1], results_dir=tmp_path / "remote", chunk_size=3, progress=False,
                            client=cluster.client)
    _assert_identical(local, remote)
    assert len(cluster.client.scheduler_info()["workers"]) == 2


def test_a_worker_killed_mid_run_loses_nothing(tmp_path, cluster):
    spec = aerospace_experiment()
    n_mc, chunk = 20, 2
    folder = tmp_path / "remote"
    result, error = {}, []

    def run():
        try:
            result["res"] = run_experiment(spec, n_mc, seed=[5, 1], results_dir=folder, chunk_size=chunk,
                                           progress=False, client=cluster.client)
        except Exception as exc:   # reported by the assertion below
            error.append(exc)

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.time() + 300
    while not list(folder.rglob("*.npz")):     # the first chunk is stored: the run is under way
        assert time.time() < deadline and thread.is_alive(), error
        time.sleep(0.05)
    stored_at_kill = len(list(folder.rglob("*.npz")))
    victim = cluster.workers[0]
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=30)
    thread.join(timeout=600)
    assert not error, error
    assert stored_at_kill < n_mc // chunk, "the run ended before the kill: the test checked nothing"
    assert len(list(folder.rglob("*.npz"))) == n_mc // chunk
    assert len(cluster.client.scheduler_info()["workers"]) == 1
    local = run_experiment(spec, n_mc, seed=[5, 1], results_dir=tmp_path / "local", chunk_size=chunk, progress=False)
    _assert_identical(local, result["res"])


def test_a_study_on_the_cluster_equals_a_local_run(tmp_path, cluster):
    from ddfilter_lite.comparison.open_questions import filtered_or_predicted_replica
    from ddfilter_lite.comparison.studies import cluster_client, run_study

    spec = dataclasses.replace(univariate_experiment("E2"), n_vl=200)
    local = run_study("fp", filtered_or_predicted_replica, 6, 4, tmp_path / "l", args=(spec,), chunk_size=2,
                      progress=False)
    client = cluster_client(cluster.address)
    try:
        remote = run_study("fp", filtered_or_predicted_replica, 6, 4, tmp_path / "r", args=(spec,), chunk_size=2,
                           progress=False, client=client)
    finally:
        client.close()
    for k in local.arrays:
        np.testing.assert_array_equal(local.arrays[k], remote.arrays[k], err_msg=k)
    assert cluster_client(None) is None
    with pytest.raises(ValueError, match="scheduler must be a Dask scheduler address"):
        cluster_client("localhost")


def test_the_chapter_7_notebook_runs_on_the_cluster_with_the_local_results(tmp_path, cluster):
    # ./run book --only ch07_univariate -p scheduler tcp://127.0.0.1:PORT -p n_mc N, as the Reproduce page says
    from booktools import build

    params = {"scheduler": cluster.address, "n_mc": 8, "n_residual": 8}
    report = build.build_book(out=tmp_path, only=["ch07_univariate"], parameters=params, html=False,
                              log=lambda *a: None)
    assert [r.error for r in report.notebooks] == [None]
    assert report.notebooks[0].parameters == params
    stored = tmp_path / "_build" / "montecarlo"
    for name in ("E1", "E2"):
        remote = run_experiment(univariate_experiment(name), 8, seed=[2022, int(name[1:])], results_dir=stored,
                                chunk_size=100, progress=False)    # reused from the cluster's chunks
        local = run_experiment(univariate_experiment(name), 8, seed=[2022, int(name[1:])],
                               results_dir=tmp_path / "local", chunk_size=100, progress=False)
        _assert_identical(local, remote)
