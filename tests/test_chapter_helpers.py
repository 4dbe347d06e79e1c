"""The chapters' study code moved out of the notebook cells (Chapters 5, 6 and 7.3), and the chapter figures.

Every replica function is compared with the package calls it stands for, made by hand on a
generator with the same seed; the sweep with one run_experiment call per size; the sweep's
table with hand aggregation of the stored arrays. The figure functions are checked on small
synthetic input: the axes they draw and the values on them.
"""

from functools import partial

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from booktools.chapters import ch04, ch05, ch06, ch07  # noqa: E402
from ddfilter_lite.comparison.experiments import (  # noqa: E402
    aerospace_experiment,
    array_name,
    univariate_experiment,
)
from ddfilter_lite.comparison.montecarlo import ExperimentResults, run_experiment, run_replicas, run_sweep  # noqa: E402
from ddfilter_lite.direct.arx import fit_arx  # noqa: E402
from ddfilter_lite.direct.oe import fit_oe  # noqa: E402
from ddfilter_lite.direct.replicas import barrier_replica, oe_arx_replica, oe_replica  # noqa: E402
from ddfilter_lite.foundations.models import LinearStateSpace, random_model, simulate, stationary_initial  # noqa: E402
from ddfilter_lite.standard import identification  # noqa: E402
from ddfilter_lite.standard.covariance import autocovariance_least_squares  # noqa: E402
from ddfilter_lite.standard.datasets import simulate_identification  # noqa: E402
from ddfilter_lite.standard.replicas import (  # noqa: E402
    als_elements_replica,
    als_lags_replica,
    als_paths_replica,
    als_replica,
    identification_replica,
)

E3 = univariate_experiment("E3")
UNI = dict(model=E3.model, Sigma_e=E3.Sigma_e)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _rng(k):
    return np.random.default_rng([31, k])


# -- Chapter 5's replicas ---------------------------------------------------------------

def test_identification_replica_is_the_hand_calls_on_the_same_stream():
    got = identification_replica(_rng(1), 0, **UNI, n=400)
    d = simulate_identification(E3.model, 400, E3.Sigma_e, _rng(1)).data
    assert got == {"A_LS": identification.a_least_squares(d)[0, 0], "A_IV": identification.a_instrumental(d)[0, 0],
                   "C_LS": identification.c_least_squares(d)[0, 0], "C_IV": identification.c_instrumental(d)[0, 0]}


def test_als_replica_is_the_hand_calls_on_the_same_stream():
    got = als_replica(_rng(2), 0, **UNI, n=400, m=10)
    d = simulate_identification(E3.model, 400, E3.Sigma_e, _rng(2)).data
    res = autocovariance_least_squares(identification.a_instrumental(d), identification.c_instrumental(d), d.y, m=10)
    res_true = autocovariance_least_squares(E3.model.A, E3.model.C, d.y, m=10)
    assert got == {"Q_constrained": res.Q[0, 0], "R_constrained": res.R[0, 0], "Q_iv_ls": res.Q_ls[0, 0],
                   "R_iv_ls": res.R_ls[0, 0], "Q_true_ls": res_true.Q_ls[0, 0], "R_true_ls": res_true.R_ls[0, 0]}


def test_als_paths_replica_is_the_hand_calls_and_the_paths_agree():
    got = als_paths_replica(_rng(3), 0, **UNI, n=100, m=15)
    y = simulate_identification(E3.model, 100, E3.Sigma_e, _rng(3)).data.y
    a = autocovariance_least_squares(E3.model.A, E3.model.C, y, method="nnls")
    b = autocovariance_least_squares(E3.model.A, E3.model.C, y, method="sdp")
    assert got["gap"] == abs(a.Q[0, 0] - b.Q[0, 0]) + abs(a.R[0, 0] - b.R[0, 0]) and got["gap"] < 1e-6
    assert got["active"] == bool(a.Q_ls[0, 0] < 0 or a.R_ls[0, 0] < 0)


def test_als_lags_replica_is_the_hand_call_and_one_lag_is_rank_one():
    for m in (1, 5):
        got = als_lags_replica(_rng(4), 0, **UNI, n=500, m=m)
        y = simulate_identification(E3.model, 500, E3.Sigma_e, _rng(4)).data.y
        res = autocovariance_least_squares(E3.model.A, E3.model.C, y, m=m)
        assert got == {"Q_ls": res.Q_ls[0, 0], "R_ls": res.R_ls[0, 0], "rank": res.rank}
    assert als_lags_replica(_rng(4), 0, **UNI, n=500, m=1)["rank"] == 1


def test_als_elements_replica_names_each_unknown_three_ways():
    aero = aerospace_experiment().model
    plant = stationary_initial(LinearStateSpace(aero.A, aero.C, aero.Q, aero.R))
    got = als_elements_replica(_rng(5), 0, plant, 3000, m=15, q_structure="diagonal")
    y = simulate(plant, 3000, _rng(5)).y
    rule = autocovariance_least_squares(plant.A, plant.C, y, q_structure="diagonal")
    pick = autocovariance_least_squares(plant.A, plant.C, y, q_structure="diagonal", selection="solver")
    assert rule.names == ["Q[0,0]", "Q[1,1]", "Q[2,2]", "R[0,0]"] and got["rank"] == rule.rank < 4
    for k, name in enumerate(rule.names[:3]):
        assert got[name] == rule.Q[k, k] and got[f"{name} ls"] == rule.Q_ls[k, k] and got[f"{name} solver"] == pick.Q[k, k]
    assert (got["R[0,0]"], got["R[0,0] ls"], got["R[0,0] solver"]) == (rule.R[0, 0], rule.R_ls[0, 0], pick.R[0, 0])


def test_chapter5_replicas_reject_a_model_they_cannot_take():
    three = aerospace_experiment().model
    for fn in (identification_replica, als_replica, als_paths_replica):
        with pytest.raises(ValueError, match="univariate"):
            fn(_rng(0), 0, three, 0.01 * np.eye(3), 100)
    with pytest.raises(TypeError, match="LinearStateSpace"):
        als_elements_replica(_rng(0), 0, "model", 100)


def test_replicas_bound_with_partial_run_in_worker_processes_with_the_same_numbers():
    one = partial(identification_replica, **UNI, n=200)
    serial = run_replicas(one, 6, seed=[31, 9], progress=False)
    parallel = run_replicas(one, 6, seed=[31, 9], progress=False, n_workers=2)
    assert serial.results == parallel.results


# -- Chapter 6's replicas ---------------------------------------------------------------

def test_oe_arx_replica_is_the_hand_fits_by_name():
    got = oe_arx_replica(_rng(6), 0, **UNI, n=300)
    d = simulate_identification(E3.model, 300, E3.Sigma_e, _rng(6)).data
    oe, arx = fit_oe(d), fit_arx(d)
    assert got == {"A1_OE": oe.theta[0, 0], "By0_OE": oe.theta[0, 1], "A1_ARX": arx.theta[0, 0],
                   "By0_ARX": arx.theta[0, 1], "nfev": oe.n_iterations}
    assert got["A1_OE"] == oe.filter.A1[0, 0] and got["By0_OE"] == oe.filter.By0[0, 0]
    with pytest.raises(ValueError, match="univariate without input"):
        oe_arx_replica(_rng(6), 0, aerospace_experiment().model, 0.04 * np.eye(3), 100)


def _three_state():
    sys3 = random_model(3, 1, 1, np.random.default_rng(2022), spectral_radius=0.8)
    return sys3.with_initial(np.zeros(3), stationary_initial(LinearStateSpace(sys3.A, sys3.C, sys3.Q, sys3.R)).P0)


def test_oe_replica_draws_the_input_first_then_the_set():
    model = _three_state()
    got = oe_replica(_rng(7), 0, model, 0.02 * np.eye(3), 300)
    rng = _rng(7)
    u = rng.normal(size=(300, 1))
    f = fit_oe(simulate_identification(model, 300, 0.02 * np.eye(3), rng, u=u).data)
    np.testing.assert_array_equal(got["theta"], f.theta)
    assert got["nfev"] == f.n_iterations


def test_barrier_replica_is_both_hand_fits():
    model, u = _three_state(), np.random.default_rng(3).normal(size=(200, 1))
    got = barrier_replica(_rng(8), 0, model, 0.02 * np.eye(3), u)
    d = simulate_identification(model, 200, 0.02 * np.eye(3), _rng(8), u=u).data
    free, kept = fit_oe(d, stable=False, raise_on_failure=False), fit_oe(d, raise_on_failure=False)
    assert got == {"rho_free": free.filter.spectral_radius(), "rho_kept": kept.filter.spectral_radius(),
                   "barrier": kept.constrained, "nfev": kept.n_iterations, "nfev_free": free.n_iterations,
                   "converged": kept.converged, "converged_free": free.converged}
    with pytest.raises(TypeError, match="LinearStateSpace"):
        barrier_replica(_rng(8), 0, None, 0.02 * np.eye(3), u)


# -- Chapter 7.3's sweep --------------------------------------------------------------

def test_run_sweep_is_one_run_experiment_per_size(tmp_path):
    make = lambda n: univariate_experiment("E6", n_id=n)
    opts = dict(n_workers=1, chunk_size=3, progress=False, solutions=("Baseline", "Direct ARX"))
    out = run_sweep(make, [60, 120], 3, seed=[5, 1], results_dir=tmp_path / "a", **opts)
    assert list(out) == [60, 120]
    for n, res in out.items():
        alone = run_experiment(make(n), 3, seed=[5, 1, n], results_dir=tmp_path / "b", **opts)
        assert alone.arrays.keys() == res.arrays.keys()
        for key in res.arrays:
            np.testing.assert_array_equal(res.arrays[key], alone.arrays[key])
    with pytest.raises(ValueError, match="distinct sizes"):
        run_sweep(make, [60, 60], 3, seed=1, results_dir=tmp_path)
    with pytest.raises(ValueError, match="non-empty"):
        run_sweep(make, [], 3, seed=1, results_dir=tmp_path)


def _results(name, rng, n=25, nz=1, solutions=tuple(ch07.FOUR), fail=()):
    arrays = {array_name("fit", s): 80 + 5 * rng.normal(size=(n, nz)) for s in solutions}
    arrays.update({array_name("theta", s): rng.normal(size=(n, 2)) for s in solutions})
    failed = np.zeros((n, len(solutions)), bool)
    for s, i in fail:   # (solution, replica): a failed fit is NaN
        arrays[array_name("fit", s)][i] = np.nan
        failed[i, solutions.index(s)] = True
    return ExperimentResults(name, solutions, arrays, failed, np.full(failed.shape, ""))


def test_sweep_losses_table_and_summary_are_the_hand_aggregation():
    rng = np.random.default_rng(0)
    out = {100: _results("s100", rng, nz=3, fail=[("Direct", 2), ("Baseline", 5)]), 400: _results("s400", rng, nz=3)}
    mean3 = lambda f: np.mean(f, axis=1)
    loss = ch07.sweep_losses(out, mean3)
    assert list(loss) == ch07.DATA_DRIVEN == ["Standard QR", "Standard QhatRhat", "Direct"]
    for s in ch07.DATA_DRIVEN:
        for n, r in out.items():
            d = r.arrays[array_name("fit", "Baseline")].mean(axis=1) - r.arrays[array_name("fit", s)].mean(axis=1)
            assert loss[s][n] == pytest.approx(np.median(d[np.isfinite(d)]), abs=1e-12)
    table = ch07.sweep_table(out, mean3)
    assert "median loss vs Baseline: Direct" in table and f"{loss['Direct'][100]:.2f}" in table
    summary = ch07.sweep_summary(out).splitlines()
    assert summary[0].startswith("s100: 25 replicas") and "'Direct': 1" in summary[0] and "'Baseline': 1" in summary[0]


def test_sweep_paired_is_the_paired_difference_of_the_state_means_per_size():
    rng = np.random.default_rng(1)
    out = {100: _results("s100", rng, nz=3, fail=[("Direct", 4)]), 400: _results("s400", rng, nz=3),
           800: _results("s800", rng, n=6, nz=3, fail=[("Standard QR", 0)])}
    mean3 = lambda f: np.mean(f, axis=1)
    paired = ch07.sweep_paired(out, "Direct", "Standard QR", mean3)
    assert list(paired) == [100, 400, 800]
    for n, r in out.items():
        d = np.sort(r.arrays[array_name("fit", "Direct")].mean(axis=1) - r.arrays[array_name("fit", "Standard QR")].mean(axis=1))
        d = d[np.isfinite(d)]
        assert paired[n]["n"] == d.size == {100: 24, 400: 25, 800: 5}[n]
        assert paired[n]["median"] == pytest.approx(np.median(d), abs=1e-12)
        if n == 800:   # 5 finite pairs: the median, no interval
            assert paired[n]["ci"] is None and ch07.paired_interval_text(paired[n]) == "none (5 pairs)"
            continue
        # the sign-test interval: binom.ppf(0.025, n, 0.5) = 7 for 24 pairs and 8 for 25, so the
        # 7th and 18th, and the 8th and 18th order statistics
        k = {24: 7, 25: 8}[d.size]
        assert paired[n]["ci"] == (pytest.approx(d[k - 1]), pytest.approx(d[d.size - k]))
        assert ch07.paired_interval_text(paired[n], 3, signed=False) == f"[{d[k - 1]:.3f}, {d[d.size - k]:.3f}]"
    with pytest.raises(ValueError, match="at least one size"):
        ch07.sweep_paired({}, "Direct", "Standard QR", mean3)


def test_min_pairs_is_where_paired_difference_starts_to_answer():
    from ddfilter_lite.comparison.paired import paired_difference

    assert paired_difference(np.arange(ch07.MIN_PAIRS), np.zeros(ch07.MIN_PAIRS))["n"] == ch07.MIN_PAIRS
    with pytest.raises(ValueError, match="too few"):
        paired_difference(np.arange(ch07.MIN_PAIRS - 1), np.zeros(ch07.MIN_PAIRS - 1))


def test_interval_sides_and_their_prose():
    paired = {50: {"ci": (-3.0, -1.0)}, 100: {"ci": (-1.0, 2.0)}, 200: {"ci": (0.5, 1.0)}, 400: {"ci": (0.0, 1.0)},
              800: {"ci": (-2.0, 0.0)}, 1600: {"ci": None, "n": 3}}
    sides = ch07.interval_sides(paired)
    assert sides == {"above": [200], "below": [50], "across": [100, 400, 800], "undecided": [1600]}
    assert ch07.sides_phrase(sides) == ("lies above zero at size 200, lies below zero at size 50, holds zero at sizes "
                                        "100, 400, 800 and is missing at size 1600 (too few paired replicas)")
    assert ch07.sides_phrase(ch07.interval_sides({k: paired[k] for k in (200, 100, 400)})) == \
        "lies above zero at size 200 and holds zero at sizes 100, 400"
    assert ch07.sides_phrase(ch07.interval_sides({1600: paired[1600]})) == \
        "is missing at size 1600 (too few paired replicas)"
    with pytest.raises(ValueError, match="all empty"):
        ch07.sides_phrase(ch07.interval_sides({}))
    with pytest.raises(ValueError, match="interval of 1: an interval needs two numbers, the lower one first"):
        ch07.interval_sides({1: {"ci": (2.0, 1.0)}})
    assert [ch07.at_sizes(s) for s in ([], [200], (400, 800))] == ["at no size", "at size 200", "at sizes 400, 800"]
    # decided as printed (two decimals): [-0.004, -0.001] prints as [-0.00, -0.00] and holds zero (issue 24 review)
    tiny = {6000: {"ci": (-0.004, -0.001)}, 2000: {"ci": (-0.02, -0.006)}}
    assert ch07.interval_sides(tiny) == {"above": [], "below": [2000], "across": [6000], "undecided": []}
    assert ch07.interval_sides(tiny, digits=3)["below"] == [6000, 2000]


def test_overlap_phrase_compares_two_intervals():
    a, b, c, none = {"ci": (10.0, 16.0)}, {"ci": (13.0, 25.0)}, {"ci": (16.5, 20.0)}, {"ci": None, "n": 4}
    assert ch07.overlap_phrase(a, b).startswith("overlap:") and ch07.overlap_phrase(b, a).startswith("overlap:")
    assert ch07.overlap_phrase(a, {"ci": (16.0, 17.0)}).startswith("overlap:")   # touching ends overlap
    assert ch07.overlap_phrase(a, c).startswith("do not overlap:") and ch07.overlap_phrase(c, a).startswith("do not")
    assert ch07.overlap_phrase(a, none).startswith("cannot be compared") and ch07.overlap_phrase(none, a) == \
        ch07.overlap_phrase(a, none)


def test_the_counts_of_sizes_read_every_and_never_at_the_ends():
    assert ch07.count_of_sizes(7, 7) == "every size"
    assert ch07.count_of_sizes(0, 7) == "no size"
    assert ch07.count_of_sizes(3, 7) == "3 of 7 sizes"
    assert ch07.count_of_sizes(np.int64(1), 1) == "every size"
    assert ch07.behind_ahead(7, 0, 7) == "at every size, never ahead"
    assert ch07.behind_ahead(3, 1, 7) == "at 3 of 7 sizes, ahead at 1 of 7 sizes"
    assert ch07.behind_ahead(0, 4, 4) == "at no size, ahead at every size"
    assert ch07.behind_ahead(0, 0, 4) == "at no size, never ahead"
    for k, n in ((8, 7), (-1, 7), (0, 0), (1.0, 2)):
        with pytest.raises(ValueError, match="0 <= k <= n"):
            ch07.count_of_sizes(k, n)
    with pytest.raises(ValueError, match="cannot together exceed"):
        ch07.behind_ahead(5, 3, 7)

# -- the chapter figures ----------------------------------------------------------------

def _mean_line(container):
    return np.asarray(container.lines[0].get_ydata(), dtype=float)


def _hlines(ax):
    return {round(float(line.get_ydata()[0]), 12) for line in ax.get_lines()
            if len(line.get_ydata()) == 2 and line.get_ydata()[0] == line.get_ydata()[1]}


def test_identification_and_als_figures_draw_the_means_per_size():
    rng = np.random.default_rng(1)
    ident = {n: {k: rng.normal(size=12) for k in ("A_LS", "A_IV", "C_LS", "C_IV")} for n in (100, 1000)}
    fig = ch05.identification_figure(ident, {"A": 0.8, "C": 3.0}, {"A": 0.7, "C": 2.5})
    assert len(fig.axes) == 2
    for ax, name, truth, limit in zip(fig.axes, "AC", (0.8, 3.0), (0.7, 2.5)):
        assert len(ax.containers) == 2 and {truth, limit} <= _hlines(ax)
        np.testing.assert_allclose(_mean_line(ax.containers[0]), [ident[n][f"{name}_LS"].mean() for n in (100, 1000)])
    runs = {n: {f"{q}_{v}": rng.normal(size=12) for q in "QR" for v in ("true_ls", "iv_ls", "constrained")}
            for n in (200, 2000)}
    fig = ch05.als_figure(runs, {"Q": 0.01, "R": 0.1})
    assert [len(ax.containers) for ax in fig.axes] == [3, 3]
    np.testing.assert_allclose(_mean_line(fig.axes[1].containers[2]), [runs[n]["R_constrained"].mean() for n in runs])


def test_constraint_figure_joins_each_negative_estimate_to_its_projection():
    e = {"Q_iv_ls": np.array([0.1, -0.05, 0.2]), "R_iv_ls": np.array([0.1, 0.2, -0.1]),
         "Q_constrained": np.array([0.1, 0.0, 0.15]), "R_constrained": np.array([0.1, 0.18, 0.0])}
    fig = ch05.constraint_figure(e, {"Q": 0.1, "R": 0.1}, "demo")
    (ax,) = fig.axes
    assert len(ax.collections) == 2   # the two scatters
    joins = [line for line in ax.get_lines() if len(line.get_xdata()) == 2 and line.get_xdata()[0] != line.get_xdata()[1]
             and line.get_ydata()[0] != line.get_ydata()[1]]
    assert len(joins) == 2 and ax.get_title() == "demo"


def test_variance_ratio_rows_print_each_element_and_compute_each_interval_once():
    class Study:  # the two methods of CorrelationStudy the table reads, counted
        names, truth, calls = ["Q[0,0]", "R[0,0]"], np.array([0.5, 0.25]), []

        def variance_ratio(self, n):
            return np.array([1.0, 2.0]) * n

        def variance_ratio_interval(self, n):
            self.calls.append(n)
            return np.array([0.5, 1.5]) * n, np.array([1.5, 2.5]) * n

    st = Study()
    rows = ch05.variance_ratio_rows({"demo": st}, [1, 10])
    assert rows == [("demo", "Q_11", "0.5", "1.000 [0.500, 1.500]", "10.000 [5.000, 15.000]"),
                    ("demo", "R_11", "0.25", "2.000 [1.500, 2.500]", "20.000 [15.000, 25.000]")]
    assert st.calls == [1, 10]


def test_estimates_figure_draws_oe_and_arx_by_parameter_name():
    rng = np.random.default_rng(2)
    fits = {n: {f"{p}_{s}": rng.normal(size=10) for p in ch06.PARAMETERS for s in ("OE", "ARX")} for n in (200, 6000)}
    theta0 = {"A1": 0.5, "By0": 0.3}
    fig = ch06.estimates_figure(fits, theta0)
    assert len(fig.axes) == 2
    for ax, par in zip(fig.axes, ch06.PARAMETERS):
        assert len(ax.containers) == 2 and theta0[par] in _hlines(ax)
        np.testing.assert_allclose(_mean_line(ax.containers[1]), [fits[n][f"{par}_ARX"].mean() for n in fits])


def test_univariate_chapter7_figures_have_their_panels():
    rng = np.random.default_rng(3)
    specs = {n: univariate_experiment(n) for n in ("E1", "E2")}
    results = {}
    for n in specs:
        r = _results(n, rng)
        r.arrays.update({k: rng.normal(size=(25, 1, 1)) for k in "ACQR"})
        results[n] = r
    assert len(ch07.matrix_figure(results, specs, list(specs)).axes) == 4
    assert len(ch07.theta_figure(results, specs, list(specs)).axes) == 2
    (ax,) = ch07.fit_figure(results, list(specs)).axes
    assert ax.get_ylim()[1] == 100


def test_multivariate_chapter7_figures_have_their_panels():
    rng = np.random.default_rng(4)
    spec = aerospace_experiment()
    truth = spec.model
    res = _results("mv", rng, nz=3)
    res.arrays.update({k: getattr(truth, k) + 0.01 * rng.normal(size=(25, *getattr(truth, k).shape)) for k in "ACQR"})
    assert len(ch07.norms_figure(res, truth).axes) == 4
    assert len(ch07.element_figure(res, truth, "Q").axes) == 9
    assert len(ch07.element_figure(res, truth, "C").axes) == 3
    assert len(ch07.state_fit_figure(res).axes) == 1
    (ax,) = ch07.input_figure(spec).axes
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), spec.u[:, 0])
    assert ax.get_lines()[1].get_xdata()[0] == spec.n_id


def test_sweep_figure_draws_the_median_of_each_solution_per_size():
    rng = np.random.default_rng(5)
    out = {100: _results("a", rng, fail=[("Direct", 0)]), 400: _results("b", rng), 1600: _results("c", rng)}
    first = lambda f: f[:, 0]
    (ax,) = ch07.sweep_figure(out, first, "demo", ylim=(-50, 100)).axes
    lines = ax.get_lines()
    assert len(lines) == 4 and ax.get_ylim() == (-50, 100)
    for line, s in zip(lines, ch07.FOUR):
        np.testing.assert_array_equal(line.get_xdata(), sorted(out))
        np.testing.assert_allclose(line.get_ydata(), [np.nanmedian(out[n].fit(s)[:, 0]) for n in sorted(out)])


# -- Section 7.2.2 over replicas (issue 24: one record is an illustration, not evidence) -------------------------------

def test_residual_outside_multivariate_matches_correlations_computed_by_hand():
    from booktools.chapters.ch07 import residual_outside_multivariate
    from ddfilter_lite.comparison.experiments import aerospace_experiment
    from ddfilter_lite.comparison.montecarlo import replica_rngs
    from ddfilter_lite.direct import fit_oe

    spec, max_lag = aerospace_experiment(), 6
    out = residual_outside_multivariate(spec, [2022, 7], 2, max_lag=max_lag)
    assert out["auto"].shape == (2, 3, max_lag) and out["cross"].shape == (2, 3, 2, 2 * max_lag + 1)
    assert not out["failed"].any() and not out["cross"][..., max_lag].any()      # lag 0 is never counted
    # replica 1 by hand: sample correlations of the OE residual, 99 % bounds z / sqrt(N)
    d = spec.identification(replica_rngs([2022, 7], 2)[1]).data
    e = fit_oe(d).residuals
    u = np.hstack([d.y[1:], d.u[:-1]])
    n = e.shape[0]
    e0, u0 = e - e.mean(axis=0), u - u.mean(axis=0)
    bound = 2.5758293035489 / np.sqrt(n)
    for c in range(3):
        for lag in range(1, max_lag + 1):
            r = np.sum(e0[lag:, c] * e0[:-lag, c]) / np.sum(e0[:, c] ** 2)
            assert out["auto"][1, c, lag - 1] == (abs(r) > bound), (c, lag)
        for j in range(2):
            scale = np.sqrt(np.sum(e0[:, c] ** 2) * np.sum(u0[:, j] ** 2))
            for lag in range(-max_lag, max_lag + 1):
                if lag == 0:
                    continue
                # a positive lag: the residual after the input, e_(k+lag) against u_k
                r = (np.sum(e0[lag:, c] * u0[:n - lag, j]) if lag > 0 else np.sum(e0[:n + lag, c] * u0[-lag:, j])) / scale
                if abs(abs(r) - bound) > 1e-9:
                    assert out["cross"][1, c, j, lag + max_lag] == (abs(r) > bound), (c, j, lag)


def test_multivariate_residual_shares_and_the_evidence_they_give():
    from booktools.chapters.ch07 import multivariate_residual_shares, residual_share_evidence
    from ddfilter_lite.claims import RESIDUAL_ALPHA, chance_all_inside, judge

    n, L = 200, 20
    auto = np.zeros((n, 3, L), bool)
    auto[:190, 0, 0] = True            # the first component outside at lag 1 in 95 %
    auto[:20, 2, 0] = True             # the third in 10 %: above the 1 % of chance, but no majority
    cross = np.zeros((n, 3, 2, 2 * L + 1), bool)
    cross[:100, 1, 0, 3] = True        # a negative lag in half of them
    out = {"auto": auto, "cross": cross, "failed": np.zeros(n, bool)}
    s = multivariate_residual_shares(out, L)
    assert s["e1: lag 1"] == (190, n) and s["e3: lag 1"] == (20, n) and s["e2: any lag"] == (0, n)
    assert s["cross, residual before the input"] == (100, n) and s["cross, residual after the input"] == (0, n)
    v = judge("7.2.2-oe-auto-violations", residual_share_evidence(out, ["e1: lag 1", "e3: lag 1"], RESIDUAL_ALPHA, L))
    assert v.verdict == "partly" and [p[1] for p in v.parts] == ["holds", "partial"]
    cross_chance = 1 - chance_all_inside(s["n_cross_lags"])
    v = judge("7.2.2-positive-lag-cross", residual_share_evidence(
        out, ["cross, residual before the input", "cross, residual after the input"], cross_chance, L))
    assert v.verdict == "refuted"          # 50 % and 0 %: no more often than the 70 % of chance over 120 lags
    out["failed"][:10] = True              # failed fits are left out of every count
    assert multivariate_residual_shares(out, L)["e1: lag 1"] == (180, n - 10)


def test_the_lag_scan_repeats_the_table_network_of_its_r_and_the_phrase_says_so():
    import doctest

    from ddfilter_lite.direct.lorenz import lag_matrix, scan_lags, select_network, simulate_lorenz

    result = doctest.DocTestRunner().run(doctest.DocTestFinder().find(ch04.scan_table_agreement)[0])
    assert result.attempted == 3 and result.failed == 0
    d = simulate_lorenz(700, np.random.default_rng(5), burn_in=100)
    X, off = lag_matrix(d.y, 2), 1
    cut = 500 - off
    _, table = select_network(X[:cut], d.z[off:][:cut], X[cut:], d.z[off:][cut:], rs=[2, 3], seed=4, restarts=1,
                              max_nfev=25)
    scan = scan_lags(d, 500, [1, 2], r=3, seed=4, restarts=1, max_nfev=25)
    assert scan[1][2] == np.sqrt(table[3][0])   # the same network, to the bit
    assert ch04.scan_table_agreement(scan, table, 2) == f"here n = 2, r = 3: a validation RMSE of {scan[1][2]:.2f} in both"
    assert ch04.scan_table_agreement(scan, table, 4) == "here they share none"
