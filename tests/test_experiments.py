"""Chapter 7: experiment definitions, one replica step by step, the runner's determinism, failures, resume."""

import os

import numpy as np
import pytest

import ddfilter_lite.comparison.experiments as experiments_mod
import ddfilter_lite.comparison.solutions as solutions_mod
from ddfilter_lite.comparison.experiments import (
    SOLUTIONS,
    aerospace_experiment,
    multisine,
    refilter,
    run_replica,
    univariate_experiment,
)
from ddfilter_lite.comparison.metrics import filter_fit, nrmse_fit, snr
from ddfilter_lite.comparison.montecarlo import replica_rngs, run_experiment
from ddfilter_lite.direct import MAX_STARTS, fit_arx, fit_oe
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.standard.identification import IdentificationData
from ddfilter_lite.standard.solution import standard_solution


@pytest.mark.parametrize("name", ["E1", "E3", "E5"])
def test_realized_snr_matches_the_labels(name):
    # Table 7.1 read as standard deviations: mean SNR over 30 replicas within 4 standard errors of the label
    e = univariate_experiment(name)
    sy, sz = [], []
    for rng in replica_rngs(31, 30):
        tr, z = e.simulate(rng)
        sy.append(snr(tr.x[e.n_id:] @ e.model.C.T, tr.v[e.n_id:])[0])
        sz.append(snr(tr.x[: e.n_id], z - tr.x[: e.n_id])[0])
    for s in (np.array(sy), np.array(sz)):
        assert abs(s.mean() - e.snr_label) < 4 * s.std(ddof=1) / np.sqrt(s.size)


def test_experiment_definitions():
    e6 = univariate_experiment("E6")
    assert (e6.n_id, e6.n_vl, e6.snr_label) == (200, 4000, 3.0)
    np.testing.assert_allclose(e6.model.Q, [[0.01]])  # printed 0.1 is a standard deviation
    aero = aerospace_experiment()
    assert aero.u.shape == (4200, 1) and aero.model.nu == 1
    with pytest.raises(KeyError, match="Table 7.1 has"):
        univariate_experiment("E9")


def test_multisine_is_periodic_and_in_range():
    u = multisine(4200)
    assert np.isclose(np.max(np.abs(u)), 0.1) and u.shape == (4200, 1)
    np.testing.assert_allclose(u, multisine(4200))  # the same input in every replica
    k = np.arange(4200)
    spectrum = np.abs(np.fft.rfft(u[:, 0]))
    assert np.sum(spectrum > 1e-6 * spectrum.max()) == 10  # ten harmonics of 1/4200
    with pytest.raises(ValueError, match="band"):
        multisine(100, band=(0.5, 0.2))
    del k


def test_nrmse_fit_closed_forms():
    z = np.sin(np.linspace(0, 10, 200))
    assert nrmse_fit(z, z)[0] == pytest.approx(100.0)
    assert nrmse_fit(z, np.full_like(z, z.mean()))[0] == pytest.approx(0.0)
    assert nrmse_fit(z, z + 0.5 * (z - z.mean()))[0] == pytest.approx(50.0)
    assert nrmse_fit(z, np.full_like(z, np.inf))[0] == -np.inf
    with pytest.raises(ValueError, match="constant"):
        nrmse_fit(np.ones(10), np.ones(10))


@pytest.mark.parametrize("make", [lambda: univariate_experiment("E6"), aerospace_experiment],
                         ids=["univariate", "aerospace (input, three states)"])
def test_filter_fit_equals_nrmse_of_apply(make):
    # the compiled pass against the two-step definition: apply the filter, then Eq. (7.20)
    e = make()
    u_of = (lambda tr: tr.u) if e.model.nu else (lambda tr: None)
    for rng in replica_rngs(12, 3):
        tr, z = e.simulate(rng)
        u, n = u_of(tr), e.n_id
        d = IdentificationData(tr.y[:n], z, None if u is None else u[:n])
        for flt in (fit_arx(d).filter, steady_state_kalman(e.model).filter):
            whole = nrmse_fit(tr.x[n:], flt.apply(tr.y, u)[n:])
            late = nrmse_fit(tr.x[n:], flt.apply(tr.y[n:], None if u is None else u[n:],
                                                  u_prev=None if u is None else u[n - 1]))
            np.testing.assert_allclose(filter_fit(flt, tr.y, tr.x, n, u), whole, rtol=0, atol=1e-10)
            np.testing.assert_allclose(filter_fit(flt, tr.y, tr.x, n, u, restart=True), late, rtol=0, atol=1e-10)
            assert not np.allclose(whole, late, rtol=0, atol=1e-6)  # the two starts are told apart


def test_filter_fit_scores_a_diverging_filter_and_rejects_bad_input():
    from ddfilter_lite.foundations.kalman import SteadyStateFilter

    y = np.random.default_rng(0).normal(size=(2000, 1))
    z = np.sin(np.arange(2000.0))[:, None]
    diverging = SteadyStateFilter.from_theta(np.array([[1.5, 1.0]]), 1, 0)
    assert filter_fit(diverging, y, z, 100)[0] == -np.inf
    flt = SteadyStateFilter.from_theta(np.array([[0.5, 1.0]]), 1, 0)
    np.testing.assert_allclose(filter_fit(flt, y, z, 0), nrmse_fit(z, flt.apply(y)), rtol=0, atol=1e-10)
    with pytest.raises(ValueError, match="start must be an integer"):
        filter_fit(flt, y, z, 1999)
    with pytest.raises(ValueError, match="start must be an integer"):
        filter_fit(flt, y, z, 2.5)
    with pytest.raises(ValueError, match="z must have shape"):
        filter_fit(flt, y, z[:10], 0)
    with pytest.raises(ValueError, match="y contains NaN"):
        filter_fit(flt, np.full((2000, 1), np.nan), z, 0)
    with pytest.raises(ValueError, match="constant"):
        filter_fit(flt, y, np.ones((2000, 1)), 0)
    with pytest.raises(TypeError, match="SteadyStateFilter"):
        filter_fit("filter", y, z, 0)
    with_input = SteadyStateFilter.from_theta(np.array([[0.5, 1.0, 0.2]]), 1, 1)
    with pytest.raises(ValueError, match="restart=True needs start >= 1"):
        filter_fit(with_input, y, z, 0, u=y, restart=True)


def test_replica_equals_the_chapter_functions_step_by_step():
    e = univariate_experiment("E6")
    values, failures = run_replica(e, replica_rngs(77, 1)[0])
    assert failures == {}
    # the same replica by hand, from the same stream
    tr, z = e.simulate(replica_rngs(77, 1)[0])
    d = IdentificationData(tr.y[: e.n_id], z)
    filters = {
        "Baseline": steady_state_kalman(e.model).filter,
        "Standard QR": standard_solution(d, Q=e.model.Q, R=e.model.R).filter,
        "Standard QhatRhat": standard_solution(d).filter,
        "Direct": fit_oe(d).filter,
        "Direct ARX": fit_arx(d).filter,
    }
    for name, flt in filters.items():
        fit = nrmse_fit(tr.x[e.n_id:], flt.apply(tr.y)[e.n_id:])
        np.testing.assert_allclose(values[experiments_mod.array_name("fit", name)], fit, rtol=1e-12)
        np.testing.assert_allclose(values[experiments_mod.array_name("theta", name)], flt.theta.ravel(), rtol=1e-12)


def test_results_do_not_depend_on_workers_or_chunks(tmp_path):
    e = univariate_experiment("E6")
    one = run_experiment(e, 8, seed=5, results_dir=tmp_path / "a", n_workers=1, chunk_size=8, progress=False)
    two = run_experiment(e, 8, seed=5, results_dir=tmp_path / "b", n_workers=2, chunk_size=3, progress=False)
    for key in one.arrays:
        np.testing.assert_array_equal(one.arrays[key], two.arrays[key])
    np.testing.assert_array_equal(one.failed, two.failed)


def test_failures_are_counted_per_solution(tmp_path, monkeypatch):
    def broken(data, **kwargs):
        raise RuntimeError("injected solver failure")

    monkeypatch.setattr(solutions_mod, "fit_oe", broken)
    res = run_experiment(univariate_experiment("E6"), 4, seed=1, results_dir=tmp_path, n_workers=1, chunk_size=2,
                         progress=False)
    counts = res.failure_counts()
    assert counts["Direct"] == {"RuntimeError": 4}
    assert all(counts[s] == {} for s in SOLUTIONS if s not in ("Direct", "Standard QhatRhat"))
    assert np.all(np.isnan(res.fit("Direct"))) and np.all(np.isfinite(res.fit("Baseline")))
    j = res.solutions.index("Direct")
    assert all("injected solver failure" in m for m in res.messages[:, j])


def test_an_interrupted_run_resumes_without_losing_finished_replicas(tmp_path, capsys):
    e = univariate_experiment("E6")
    first = run_experiment(e, 6, seed=3, results_dir=tmp_path, n_workers=1, chunk_size=2, progress=False)
    (folder,) = list(tmp_path.iterdir())
    chunks = sorted(folder.glob("replicas_*.npz"))
    assert len(chunks) == 3
    kept = {p: os.stat(p).st_mtime_ns for p in chunks[:2]}
    chunks[2].unlink()  # the run was interrupted before its last chunk
    again = run_experiment(e, 6, seed=3, results_dir=tmp_path, n_workers=1, chunk_size=2, progress=True)
    assert "resuming, 4 of 6 replicas already stored" in capsys.readouterr().out
    assert first.n_stored == 0 and again.n_stored == 4   # the resumed run computed only the missing chunk
    reused = run_experiment(e, 6, seed=3, results_dir=tmp_path, n_workers=1, chunk_size=2, progress=False)
    assert reused.n_stored == 6
    assert all(os.stat(p).st_mtime_ns == t for p, t in kept.items())  # finished chunks untouched
    for key in first.arrays:
        np.testing.assert_array_equal(first.arrays[key], again.arrays[key])


def test_identical_results_on_a_local_dask_cluster(tmp_path):
    # the same runner on a Dask cluster (two worker processes) gives the same numbers as locally
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    e = univariate_experiment("E6")
    local = run_experiment(e, 6, seed=11, results_dir=tmp_path / "local", n_workers=1, chunk_size=2, progress=False)
    # the scheduler's HTTP routes on a free port (not 8787, which another test's cluster may hold)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      silence_logs=50) as cluster, Client(cluster) as client:
        remote = run_experiment(e, 6, seed=11, results_dir=tmp_path / "dask", chunk_size=2, progress=False,
                                client=client)
    for key in local.arrays:
        np.testing.assert_array_equal(local.arrays[key], remote.arrays[key])


def test_shared_identification_and_direct_optimality_with_input():
    # the multivariate replica: the standard filters from the shared IV step equal standard_solution's,
    # and the Direct fit's optimality is stored next to its filter
    e = aerospace_experiment()
    values, failures = run_replica(e, replica_rngs(78, 1)[0])
    tr, z = e.simulate(replica_rngs(78, 1)[0])
    d = IdentificationData(tr.y[: e.n_id], z, tr.u[: e.n_id])
    for name, flt in (("Standard QR", standard_solution(d, Q=e.model.Q, R=e.model.R, B=e.model.B).filter),
                      ("Standard QhatRhat", standard_solution(d, B=e.model.B).filter)):
        np.testing.assert_allclose(values[experiments_mod.array_name("theta", name)], flt.theta.ravel(), rtol=1e-10)
    oe = fit_oe(d, raise_on_failure=False)
    assert values["optimality_Direct"] == oe.optimality and values["nfev_Direct"] == oe.n_iterations
    assert ("Direct" in failures) == (not oe.converged)
    if oe.converged:
        np.testing.assert_allclose(values["theta_Direct"], oe.theta.ravel(), rtol=1e-12)


def test_a_non_converged_direct_fit_is_a_counted_failure(tmp_path, monkeypatch):
    capped = lambda data, **kw: fit_oe(data, max_nfev=2, **kw)  # noqa: E731
    monkeypatch.setattr(solutions_mod, "fit_oe", capped)
    res = run_experiment(univariate_experiment("E6"), 3, seed=2, results_dir=tmp_path, n_workers=1, chunk_size=3,
                         progress=False)
    assert res.failure_counts()["Direct"] == {"ConvergenceError": 3}
    nfev = res.arrays["nfev_Direct"]  # 2 per data-only start tried
    assert np.all(res.arrays["optimality_Direct"] > 1e-5) and np.all((nfev >= 2) & (nfev <= 2 * MAX_STARTS))


def test_variants_name_what_changed_and_reject_bad_settings():
    e = aerospace_experiment()
    assert (e.direct_barrier, e.filter_start) == (True, "record") and e.variant() is e
    v = e.variant(direct_barrier=False, filter_start="validation")
    assert v.name == "aerospace[no barrier, start N_ID]" and not v.direct_barrier
    assert v.model is e.model and v.n_id == e.n_id
    with pytest.raises(ValueError, match="filter_start must be one of"):
        e.variant(filter_start="k=N_ID")


def test_validation_start_runs_the_filter_from_zero_at_n_id():
    # (7.19b)/(7.24b): the estimate at k = N_ID uses only y_{N_ID} and u_{N_ID - 1}, from z_hat = 0
    e = aerospace_experiment().variant(filter_start="validation")
    values, failures = run_replica(e, replica_rngs(79, 1)[0], solutions=("Baseline", "Direct ARX"))
    assert failures == {}
    tr, _ = e.simulate(replica_rngs(79, 1)[0])
    flt = steady_state_kalman(e.model).filter
    z, n_id = np.zeros(3), e.n_id
    est = []
    for k in range(n_id, e.n):  # the reference recursion (6.18), one step at a time
        z = flt.A1 @ z + flt.By0 @ tr.y[k] + flt.Bu1 @ tr.u[k - 1]
        est.append(z)
    np.testing.assert_allclose(values["fit_Baseline"], nrmse_fit(tr.x[n_id:], np.array(est)), rtol=1e-10)
    record, _ = run_replica(aerospace_experiment(), replica_rngs(79, 1)[0], solutions=("Baseline",))
    assert np.all(values["fit_Baseline"] < record["fit_Baseline"])  # the transient of a cold start costs fit


def test_refilter_rescores_the_stored_filters_as_a_run_of_the_variant_would(tmp_path):
    e = univariate_experiment("E6")
    res = run_experiment(e, 6, seed=11, results_dir=tmp_path, chunk_size=6, progress=False)
    same = refilter(e, res, seed=11, filter_start="record")
    for sol in res.solutions:  # the stored filters applied as stored: the stored fits, bit for bit
        np.testing.assert_array_equal(same.fit(sol), res.fit(sol))
    moved = refilter(e, res, seed=11, filter_start="validation")
    direct = run_experiment(e.variant(filter_start="validation"), 6, seed=11, results_dir=tmp_path, chunk_size=6,
                            progress=False)
    assert moved.experiment == direct.experiment == "E6[start N_ID]"
    for sol in res.solutions:
        np.testing.assert_allclose(moved.fit(sol), direct.fit(sol), rtol=1e-12)
    np.testing.assert_array_equal(moved.failed, res.failed)
    with pytest.raises(ValueError, match="replica 0: the data simulated from seed 12 are not those of the stored run"):
        refilter(e, res, seed=12, filter_start="validation")
    # two worker processes score every replica as one process does, bit for bit
    two = refilter(e, res, seed=11, filter_start="validation", n_workers=2)
    for sol in res.solutions:
        assert two.fit(sol).tobytes() == moved.fit(sol).tobytes()
