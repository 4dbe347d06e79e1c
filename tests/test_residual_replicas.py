"""The residual analyses of Sections 7.1.6 and 7.2.2 over replicas, stored and reused by the results store.

The rows computed in this process, through the store, with two workers and read back from the
store are the same bits; they equal the one-record analysis of each replica done by hand; a
failed multivariate fit is a row of its own, flagged; a replica that raises is named, never
dropped; and the module is part of the fingerprint, so editing it invalidates what is stored.
"""

import numpy as np
import pytest

from ddfilter_lite.comparison import residual_replicas as rr
from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
from ddfilter_lite.comparison.montecarlo import replica_rngs
from ddfilter_lite.direct import fit_oe
from ddfilter_lite.direct.arx import fit_arx
from ddfilter_lite.direct.residuals import residual_analysis
from ddfilter_lite.engine.environment import science_sources

E6 = univariate_experiment("E6")


def _same(a, b):
    assert sorted(a) == sorted(b)
    for key in a:
        assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape and np.array_equal(a[key], b[key]), key


def test_stored_rows_are_the_computed_ones_bit_for_bit_and_reused(tmp_path):
    args = (E6, 8, 0.99)
    here = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, args, [2022, 6], 12)
    stored = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, args, [2022, 6], 12, tmp_path)
    folders = list(tmp_path.glob("residuals-E6-*"))
    assert len(folders) == 1 and list(folders[0].glob("replicas_*.npz"))
    blocks = {p: p.stat().st_mtime_ns for p in folders[0].glob("replicas_*.npz")}
    again = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, args, [2022, 6], 12, tmp_path)
    assert {p: p.stat().st_mtime_ns for p in folders[0].glob("replicas_*.npz")} == blocks   # read, not rewritten
    two = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, args, [2022, 6], 12, tmp_path / "w2",
                          n_workers=2)
    for other in (stored, again, two):
        _same(here, other)
    assert here["OE auto"].dtype == float and here["OE auto"].shape == (12, 8) and here["ARX cross"].shape == (12, 17)
    assert set(np.unique(np.concatenate([v.ravel() for v in here.values()]))) <= {0.0, 1.0}


def test_on_a_dask_cluster_the_rows_are_computed_there_and_are_the_same_bits(tmp_path):
    """The Dask route of the Chapter 7 pages reaches their residual analyses too: every replica's row is computed by
    a cluster task (counted in the task stream), stored or in memory, and the rows are the local ones, bit for bit."""
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster, get_task_stream

    args = (E6, 6, 0.99)
    here = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, args, [2022, 6], 6)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      silence_logs=50) as cluster, Client(cluster) as client:
        with get_task_stream(client) as in_memory:
            remote = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, args, [2022, 6], 6,
                                             client=client)
        with get_task_stream(client) as stored_run:
            stored = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, args, [2022, 6], 6,
                                             tmp_path, client=client)
    assert in_memory.data and stored_run.data   # the work went to the cluster
    assert list(tmp_path.glob("residuals-E6-*/replicas_*.npz"))
    for other in (remote, stored):
        _same(here, other)


def test_each_row_is_that_replicas_residual_analysis_done_by_hand():
    max_lag = 10
    rows = rr.stacked_replica_rows("residuals-E6", rr.oe_arx_residual_replica, (E6, max_lag, 0.99), [2022, 6], 5)
    for i, rng in enumerate(replica_rngs([2022, 6], 5)):
        d = E6.identification(rng).data
        for fit in (fit_oe(d), fit_arx(d)):
            ra = residual_analysis(fit.residuals, d.y[1:], max_lag=max_lag, level=0.99)
            auto = sorted(lag for c, lag in ra.auto_violations if c == 0)
            cross = sorted(lag for c, j, lag in ra.cross_violations if c == 0 and j == 0 and lag)
            assert list(np.flatnonzero(rows[f"{fit.structure} auto"][i]) + 1) == auto
            assert list(np.flatnonzero(rows[f"{fit.structure} cross"][i]) - max_lag) == cross
    assert not rows["OE cross"][:, max_lag].any()   # lag 0 is never counted


def test_a_failed_multivariate_fit_is_a_flagged_row_of_zeros(monkeypatch):
    import ddfilter_lite.direct as direct

    spec = aerospace_experiment()
    rng = replica_rngs([2022, 7], 1)[0]
    good = rr.oe_residual_replica(spec, 4, 0.99, replica_rngs([2022, 7], 1)[0])

    def fails(data):
        raise RuntimeError("no convergence")

    monkeypatch.setattr(direct, "fit_oe", fails)
    row = rr.oe_residual_replica(spec, 4, 0.99, rng)
    assert bool(row["failed"]) and not bool(good["failed"])
    assert row["auto"].shape == good["auto"].shape == (3, 4) and row["cross"].shape == good["cross"].shape == (3, 2, 9)
    assert not row["auto"].any() and not row["cross"].any()


def raising_replica(rng):
    if rng.random() < 0.5:
        raise ValueError("this replica cannot be analysed")
    return {"x": np.zeros(2)}


def test_a_replica_that_raises_is_named_not_dropped(tmp_path):
    with pytest.raises(RuntimeError, match=r"of 'broken' raised; replica \d+: ValueError: this replica cannot"):
        rr.stacked_replica_rows("broken", raising_replica, (), 3, 20, tmp_path)
    with pytest.raises(ValueError, match="cannot be analysed"):
        rr.stacked_replica_rows("broken", raising_replica, (), 3, 20)


def test_the_module_is_part_of_the_fingerprint_of_stored_results():
    names = {p.name for p in science_sources()}
    assert "residual_replicas.py" in names and "evidence_univariate.py" not in names
