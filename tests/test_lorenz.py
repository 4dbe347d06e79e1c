"""The Lorenz example (Section 4.2.5): simulator, network gradient, trainer, EKF."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ddfilter_lite.direct.lorenz import (
    Network,
    ekf_lorenz,
    fit_network,
    lag_matrix,
    lorenz_step,
    scan_lags,
    select_network,
    simulate_lorenz,
)


def test_first_steps_by_hand():
    # x0 = (1, 1, 1), tau = 0.01, sigma = 10, rho = 28, beta = 8/3, no burn-in
    d = simulate_lorenz(3, np.random.default_rng(0), burn_in=0, sd_v=0.0, sd_e=0.0)
    x1 = [(1 - 0.1) * 1 + 0.1 * 1, (1 - 0.01) * 1 - 0.01 * 1 * 1 + 0.28 * 1, (1 - 0.08 / 3) * 1 + 0.01 * 1 * 1]
    np.testing.assert_allclose(d.x[0], [1, 1, 1])
    np.testing.assert_allclose(d.x[1], x1, rtol=1e-14)
    np.testing.assert_allclose(d.x[2], lorenz_step(np.array(x1)), rtol=1e-14)
    np.testing.assert_allclose(d.y, d.x[:, 0])
    np.testing.assert_allclose(d.z, d.x[:, 1] * d.x[:, 2])


def test_noise_levels_and_lag_matrix():
    d = simulate_lorenz(20_000, np.random.default_rng(1))
    assert np.std(d.y - d.x[:, 0]) == pytest.approx(0.02, rel=0.03)
    assert np.std(d.z - d.z_true) == pytest.approx(20.0, rel=0.03)
    L = lag_matrix(np.arange(6.0), 3)
    np.testing.assert_array_equal(L[0], [2, 1, 0])
    assert L.shape == (4, 3)
    with pytest.raises(ValueError, match="at least n_lags"):
        lag_matrix(np.arange(2.0), 3)


def test_network_jacobian_matches_finite_differences(rng):
    r, n = 4, 3
    net = Network(rng.normal(size=Network.n_params(r, n)), r, n, np.zeros(n), np.ones(n), 0.0, 1.0)
    X = rng.normal(size=(50, n))
    J = net.jacobian(X)
    num = np.empty_like(J)
    for j in range(J.shape[1]):
        e = np.zeros(J.shape[1])
        e[j] = 1e-6
        num[:, j] = (net.raw_output(X, net.params + e) - net.raw_output(X, net.params - e)) / 2e-6
    np.testing.assert_allclose(J, num, atol=1e-8)
    # the compiled assembly writes exactly the broadcast columns [h, g_i x_j (i-major), -g, 1]
    alpha, beta, lam, _ = net._split()
    h = np.tanh(X @ beta.T - lam)
    g = (1 - h**2) * alpha
    broadcast = np.hstack([h, (g[:, :, None] * X[:, None, :]).reshape(X.shape[0], -1), -g, np.ones((X.shape[0], 1))])
    np.testing.assert_array_equal(J, broadcast)


def test_trainer_recovers_a_known_networks_output(rng):
    r, n = 3, 2
    truth = Network(np.concatenate([[1.5, -1.0, 0.7], rng.normal(size=r * n), rng.normal(size=r), [0.3]]),
                    r, n, np.zeros(n), np.ones(n), 0.0, 1.0)
    X = rng.normal(size=(2000, n))
    z = truth(X)
    net, rep = fit_network(X, z, r, np.random.default_rng(3), restarts=4, max_nfev=500)
    Xt = rng.normal(size=(500, n))
    assert np.sqrt(np.mean((net(Xt) - truth(Xt)) ** 2)) < 1e-3 * np.std(truth(Xt))


def test_selection_is_independent_of_workers():
    d = simulate_lorenz(1200, np.random.default_rng(2))
    X = lag_matrix(d.y, 3)
    z = d.z[2:]
    a, ta = select_network(X[:900], z[:900], X[900:], z[900:], rs=[2, 3], seed=1, max_nfev=30, n_workers=1)
    b, tb = select_network(X[:900], z[:900], X[900:], z[900:], rs=[2, 3], seed=1, max_nfev=30, n_workers=2)
    np.testing.assert_array_equal(a.params, b.params)
    assert {r: v[0] for r, v in ta.items()} == {r: v[0] for r, v in tb.items()}
    assert list(tb) == [2, 3]  # the table in the order of rs, though the workers took the largest first


_THREADS_SCRIPT = """
import hashlib, json
import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits
from ddfilter_lite.direct.lorenz import fit_network, lag_matrix, simulate_lorenz

blas = lambda: sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
d = simulate_lorenz(8100, np.random.default_rng(2022), burn_in=100)
X, z = lag_matrix(d.y, 3), d.z[2:]
out = {}
for threads in (2, 1):
    with threadpool_limits(threads):
        before = blas()
        net, rep = fit_network(X, z, 15, np.random.default_rng(3), restarts=1, max_nfev=40)
        digest = hashlib.sha256(net.params.tobytes() + net(X).tobytes()).hexdigest()
        out[threads] = {"before": before, "after": blas(), "nfev": rep["nfev"], "digest": digest}
print(json.dumps(out))
"""


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: OpenBLAS cannot run a second thread here")
def test_training_gives_the_same_bits_whatever_blas_threads_the_caller_has():
    # Chapter 4's size, where OpenBLAS's LAPACK gives other last bits on two threads than on one
    # (a network trained in a notebook with two BLAS threads took another path than in a one-thread
    # worker). In a fresh process without ./run's one-thread settings, so that two threads are possible.
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", _THREADS_SCRIPT], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert [out[t]["before"] for t in ("2", "1")] == [[2], [1]]   # the caller's setting, reached
    assert [out[t]["after"] for t in ("2", "1")] == [[2], [1]]    # and restored after the fit
    assert out["2"]["digest"] == out["1"]["digest"] and out["2"]["nfev"] == out["1"]["nfev"]


def test_ekf_with_the_exact_model_beats_a_trivial_predictor():
    d = simulate_lorenz(3000, np.random.default_rng(4))
    x = ekf_lorenz(d.y)
    z_ekf = x[1000:, 1] * x[1000:, 2]
    trivial = np.full(2000, d.z[:1000].mean())
    assert np.sqrt(np.mean((z_ekf - d.z_true[1000:]) ** 2)) < 0.05 * np.sqrt(np.mean((trivial - d.z_true[1000:]) ** 2))


def test_bad_input():
    with pytest.raises(ValueError, match="x0 must be a finite vector"):
        simulate_lorenz(10, np.random.default_rng(0), x0=(1.0, np.nan, 1.0))
    with pytest.raises(ValueError, match="too few samples"):
        fit_network(np.ones((5, 2)), np.ones(5), 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="NaN"):
        fit_network(np.full((100, 1), np.nan), np.ones(100), 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="finite 1-D"):
        ekf_lorenz(np.array([1.0, np.inf]))


def test_every_network_reports_how_it_stopped():
    d = simulate_lorenz(1500, np.random.default_rng(5))
    X = lag_matrix(d.y, 3)
    z = d.z[2:]
    # a cap forced small is reported as the cap, never as converged
    _, rep = fit_network(X[:1000], z[:1000], 4, np.random.default_rng(1), restarts=1, max_nfev=3)
    assert rep["stops"] == ["cap"] and rep["stop"] == "cap"
    # noisy z (sd 20): the held-out error stops improving before the cap
    _, rep = fit_network(X[:1000], z[:1000], 6, np.random.default_rng(1), restarts=2, max_nfev=2000, patience=5)
    assert all(s in ("early stop", "converged") for s in rep["stops"]) and rep["nfev"] < 4000
    # the validation rows choose r only: other validation rows, the same networks
    a, ta = select_network(X[:1000], z[:1000], X[1000:1200], z[1000:1200], rs=[2, 3], seed=1, max_nfev=200)
    b, tb = select_network(X[:1000], z[:1000], X[1200:], z[1200:], rs=[2, 3], seed=1, max_nfev=200)
    for r in (2, 3):
        assert ta[r][1]["stop"] in ("converged", "early stop", "cap", "stalled")
        assert ta[r][1]["costs"] == tb[r][1]["costs"]
    # without a held-out part: trained to convergence (exact network output, no noise)
    truth = Network(np.r_[1.0, -0.5, 0.3, -0.2, 0.8, 0.4, 0.1, 0.2], 2, 2, np.zeros(2), np.ones(2), 0.0, 1.0)
    Xt = np.random.default_rng(2).normal(size=(400, 2))
    _, rep = fit_network(Xt, truth(Xt) + 1e-3 * np.random.default_rng(3).normal(size=400), 2,
                         np.random.default_rng(4), restarts=3, max_nfev=500, holdout=0.0)
    assert "converged" in rep["stops"]


def test_a_network_is_trained_the_same_whatever_other_r_are_in_the_list():
    # select_network's promise: the generator of r is child r of SeedSequence(seed), so a network's
    # starts depend on the seed and its r alone (the lag scan's one network, rs=[r], is the grid's)
    X = np.random.default_rng(6).uniform(-1, 1, size=(400, 2))
    z = np.tanh(2 * X[:, 0]) * X[:, 1] + 0.05 * np.random.default_rng(7).normal(size=400)
    _, grid = select_network(X[:300], z[:300], X[300:], z[300:], rs=[2, 3, 4], seed=9, restarts=1, max_nfev=40)
    for r in (2, 3, 4):
        _, alone = select_network(X[:300], z[:300], X[300:], z[300:], rs=[r], seed=9, restarts=1, max_nfev=40)
        assert alone[r][0] == grid[r][0] and alone[r][1]["costs"] == grid[r][1]["costs"], r
    # and child r literally: r's network trained by fit_network from SeedSequence(9).spawn(r + 1)[r]
    from ddfilter_lite.direct.lorenz import fit_network
    _, rep = fit_network(X[:300], z[:300], 4, np.random.default_rng(np.random.SeedSequence(9).spawn(5)[4]),
                         restarts=1, max_nfev=40, holdout=0.2, patience=10)
    assert rep["costs"] == grid[4][1]["costs"]
    for bad in ([], [0], [3, -1]):
        with pytest.raises(ValueError, match="rs must list at least one neuron count, each at least 1"):
            select_network(X[:300], z[:300], X[300:], z[300:], rs=bad)


def test_scan_lags_trains_and_scores_each_lag_count_as_select_network_does():
    d = simulate_lorenz(700, np.random.default_rng(5), burn_in=100)
    rows = scan_lags(d, 500, [1, 3], r=2, seed=4, restarts=1, max_nfev=25)
    assert scan_lags(d, 500, [1, 3], r=2, seed=4, restarts=1, max_nfev=25, n_workers=2) == rows
    for (n, r, e, e_true), n_want in zip(rows, [1, 3]):
        X, o = lag_matrix(d.y, n_want), n_want - 1
        c = 500 - o
        net, _ = select_network(X[:c], d.z[o:][:c], X[c:], d.z[o:][c:], rs=[2], seed=4, restarts=1, max_nfev=25)
        assert (n, r) == (n_want, 2) and X[c:].shape[0] == 700 - 500  # the same validation times k >= N_ID
        assert e == np.sqrt(np.mean((net(X[c:]) - d.z[o:][c:]) ** 2))
        assert e_true == np.sqrt(np.mean((net(X[c:]) - d.z_true[o:][c:]) ** 2))
    with pytest.raises(ValueError, match="n_workers must be at least 1"):
        scan_lags(d, 500, [1], r=2, n_workers=0)


def test_scan_lags_refuses_a_split_that_leaves_a_side_empty():
    from ddfilter_lite.direct.lorenz import scan_lags

    d = simulate_lorenz(200, np.random.default_rng(0), burn_in=50)
    for n_id, lags in ((1, [3]), (200, [1]), (100, [0])):
        with pytest.raises(ValueError, match="n - 1 < n_id < N = 200"):
            scan_lags(d, n_id, lags, r=2, restarts=1, max_nfev=5)


def test_network_output_and_jacobian_from_a_given_hidden_layer_are_the_same_bits(rng):
    """``raw_output``/``jacobian`` with ``h = hidden(X)`` (as fit_network passes it) equal the direct calls."""
    net = Network(rng.normal(size=Network.n_params(4, 3)), 4, 3, np.zeros(3), np.ones(3), 0.0, 1.0)
    X = rng.normal(size=(50, 3))
    h = net.hidden(X)
    assert np.array_equal(net.raw_output(X, h=h), net.raw_output(X))
    assert np.array_equal(net.jacobian(X, h=h), net.jacobian(X))
