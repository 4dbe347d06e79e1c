"""The study code the chapters call: the identification-set builder, the closed-form Baseline fit,
the parameter counts (6.26)/(6.28), the OE residual autocorrelation, named replica results,
the typed unstable-filter failure and the names of the stored arrays.

Each is checked against an independent route: the same random stream by hand, a long
simulation (tolerances are a few standard errors of the simulated statistic), a fitted
filter's own parameter matrix.
"""

import numpy as np
import pytest

import ddfilter_lite.comparison.solutions as solutions_mod
from ddfilter_lite.comparison.experiments import (
    SOLUTIONS,
    aerospace_experiment,
    array_name,
    replica_layout,
    univariate_experiment,
)
from ddfilter_lite.comparison.metrics import baseline_fit, nrmse_fit
from ddfilter_lite.comparison.montecarlo import run_experiment
from ddfilter_lite.comparison.paired import columns
from ddfilter_lite.direct.arx import fit_arx
from ddfilter_lite.direct.oe import fit_oe
from ddfilter_lite.direct.parameters import parameter_counts
from ddfilter_lite.direct.residuals import autocorrelation, oe_residual_autocorrelation
from ddfilter_lite.foundations.kalman import SteadyStateFilter, UnstableFilterError, steady_state_kalman
from ddfilter_lite.foundations.models import (
    LinearStateSpace,
    desired_variable,
    random_model,
    simulate,
    stationary_initial,
)
from ddfilter_lite.foundations.recursion import transfer_coefficients
from ddfilter_lite.standard.datasets import simulate_identification


def _random_stationary(seed, nx=3, ny=1, nu=0):
    sys = random_model(nx, ny, nu, np.random.default_rng(seed), spectral_radius=0.8)
    return sys.with_initial(np.zeros(nx), stationary_initial(LinearStateSpace(sys.A, sys.C, sys.Q, sys.R)).P0)


# -- the identification-set builder -------------------------------------------------

def test_identification_set_is_the_hand_pipeline_on_the_same_stream():
    model = univariate_experiment("E3").model
    data, tr = simulate_identification(model, 300, [[0.5]], np.random.default_rng(4))
    rng = np.random.default_rng(4)
    tr2 = simulate(model, 300, rng)
    z2 = desired_variable(tr2.x, [[0.5]], rng)
    np.testing.assert_array_equal(tr.x, tr2.x)
    np.testing.assert_array_equal(data.y, tr2.y)
    np.testing.assert_array_equal(data.z, z2)
    assert data.nu == 0


def test_identification_set_keeps_the_first_n_id_samples_and_the_input():
    model = _random_stationary(1, nu=1)
    u = np.random.default_rng(2).normal(size=(120, 1))
    data, tr = simulate_identification(model, 120, 0.02 * np.eye(3), np.random.default_rng(3), u=u, n_id=80)
    assert data.n == 80 and tr.x.shape == (120, 3)
    np.testing.assert_array_equal(data.u, u[:80])
    np.testing.assert_array_equal(data.y, tr.y[:80])
    e = data.z - tr.x[:80]  # 240 draws of N(0, 0.02): their sd within 20 % (over 4 standard errors)
    assert abs(e.std() / np.sqrt(0.02) - 1) < 0.2


def test_experiment_simulate_uses_the_builder():
    e = univariate_experiment("E6")
    tr, z = e.simulate(np.random.default_rng(9))
    data, tr2 = simulate_identification(e.model, e.n, e.Sigma_e, np.random.default_rng(9), n_id=e.n_id)
    np.testing.assert_array_equal(z, data.z)
    np.testing.assert_array_equal(tr.y, tr2.y)


def test_identification_set_rejects_bad_sizes():
    model = univariate_experiment("E3").model
    with pytest.raises(ValueError, match="n_id must be in 1..n"):
        simulate_identification(model, 10, [[1.0]], np.random.default_rng(0), n_id=11)
    with pytest.raises(TypeError, match="LinearStateSpace"):
        simulate_identification("model", 10, [[1.0]], np.random.default_rng(0))


# -- the closed-form Baseline fit -----------------------------------------------------

@pytest.mark.parametrize("name", ["E1", "E6"])
def test_baseline_fit_matches_a_long_simulation(name):
    model = univariate_experiment(name).model
    flt = steady_state_kalman(model).filter
    fits = []
    for rng in (np.random.default_rng([13, i]) for i in range(20)):
        tr = simulate(model, 20_000, rng)
        fits.append(nrmse_fit(tr.x, flt.apply(tr.y))[0])
    se = np.std(fits, ddof=1) / np.sqrt(len(fits))
    assert abs(np.mean(fits) - baseline_fit(model)[0]) < 4 * se


def test_baseline_fit_of_the_three_state_example_without_input():
    m = aerospace_experiment().model
    noise_only = LinearStateSpace(m.A, m.C, m.Q, m.R, x0_mean=m.x0_mean, P0=m.P0)
    flt = steady_state_kalman(noise_only).filter
    fits = []
    for rng in (np.random.default_rng([14, i]) for i in range(20)):
        tr = simulate(noise_only, 20_000, rng)
        fits.append(nrmse_fit(tr.x, flt.apply(tr.y)))
    se = np.std(fits, axis=0, ddof=1) / np.sqrt(len(fits))
    assert np.all(np.abs(np.mean(fits, axis=0) - baseline_fit(noise_only)) < 4 * se)


# -- the parameter counts (6.26), (6.28) --------------------------------------------

@pytest.mark.parametrize("nx, ny, nu", [(1, 1, 0), (3, 1, 1)])
def test_parameter_counts_match_a_fitted_filter(nx, ny, nu):
    model = univariate_experiment("E3").model if nx == 1 else _random_stationary(5, nu=1)
    rng = np.random.default_rng(6)
    u = rng.normal(size=(400, nu)) if nu else None
    data, _ = simulate_identification(model, 400, 0.02 * np.eye(nx), rng, u=u)
    counts = parameter_counts(nx, ny, nu)
    theta = fit_arx(data).theta
    assert counts.shared == theta.size
    # the polynomial form adds A[0] = I (nx x nx) and Bu[0] = 0 (nx x nu)
    assert counts.with_fixed == theta.size + nx * nx + nx * nu
    # one transfer function per (state, input channel), each with its own denominator and numerator
    num, den = transfer_coefficients(theta[:, :nx])
    per_channel = (den.size - 1) + num.shape[0]
    assert counts.separate == nx * (ny + nu) * per_channel


def test_parameter_counts_reject_bad_sizes():
    with pytest.raises(ValueError, match="nx must be an integer >= 1"):
        parameter_counts(0, 1)
    with pytest.raises(ValueError, match="nu must be an integer >= 0"):
        parameter_counts(1, 1, -1)


# -- the OE residual autocorrelation --------------------------------------------------

def test_oe_residual_autocorrelation_matches_simulation_univariate():
    e = univariate_experiment("E3")
    n = 200_000
    data, tr = simulate_identification(e.model, n, e.Sigma_e, np.random.default_rng(21))
    rho = data.z - steady_state_kalman(e.model).filter.apply(data.y)
    formula = oe_residual_autocorrelation(e.model, e.Sigma_e, 4)
    assert formula[0, 0] == 1.0
    np.testing.assert_allclose(autocorrelation(rho, 4), formula, atol=4 / np.sqrt(n))


def test_oe_residual_autocorrelation_matches_simulation_and_the_oe_fit_three_states():
    model = _random_stationary(8)
    Se = 0.05 * np.eye(3)
    n = 100_000
    data, _ = simulate_identification(model, n, Se, np.random.default_rng(22))
    rho = data.z - steady_state_kalman(model).filter.apply(data.y)
    formula = oe_residual_autocorrelation(model, Se, 3)
    np.testing.assert_allclose(autocorrelation(rho, 3), formula, atol=5 / np.sqrt(n))
    oe = fit_oe(data)  # the fitted filter's residuals have the same colour
    np.testing.assert_allclose(autocorrelation(oe.residuals, 3), formula, atol=0.02)


# -- named results, typed failures, stored names -------------------------------------

def test_columns_names_replica_results():
    out = columns([{"A": 1.0, "C": [1.0, 2.0]}, {"A": 1.5, "C": [3.0, 4.0]}])
    np.testing.assert_array_equal(out["A"], [1.0, 1.5])
    assert out["C"].shape == (2, 2)
    with pytest.raises(ValueError, match="record 1 has names"):
        columns([{"A": 1}, {"B": 2}])
    with pytest.raises(ValueError, match="empty"):
        columns([])


def test_an_unstable_filter_is_a_typed_failure_counted_by_type(tmp_path, monkeypatch):
    unstable = SteadyStateFilter([[1.2]], [[0.1]])
    with pytest.raises(UnstableFilterError, match="spectral radius of A1 is 1.2000"):
        unstable.require_stable()
    assert SteadyStateFilter([[0.5]], [[0.1]]).require_stable().is_stable()

    class Fit:   # a converged fit whose filter is unstable
        filter = unstable
        converged, optimality, gradient_norm, n_iterations = True, 0.0, 0.0, 1

    monkeypatch.setattr(solutions_mod, "fit_oe", lambda data, **kw: Fit())
    res = run_experiment(univariate_experiment("E6"), 3, seed=2, results_dir=tmp_path, n_workers=1, chunk_size=3,
                         progress=False, solutions=("Baseline", "Direct"))
    assert res.failure_counts() == {"Baseline": {}, "Direct": {"UnstableFilterError": 3}}


def test_array_names_are_made_in_one_place(tmp_path):
    e = univariate_experiment("E6")
    layout = replica_layout(e)
    for sol in SOLUTIONS:
        assert array_name("fit", sol) in layout and array_name("theta", sol) in layout
    assert array_name("fit", "Standard QR") == "fit_Standard_QR"
    with pytest.raises(ValueError, match="kind must be"):
        array_name("fits", "Direct")
    res = run_experiment(e, 2, seed=3, results_dir=tmp_path, n_workers=1, chunk_size=2, progress=False,
                         solutions=("Baseline",))
    assert res.fit("Baseline") is res.arrays[array_name("fit", "Baseline")]
