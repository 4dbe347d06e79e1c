"""The Lorenz-attractor example of thesis Section 4.2.5: the first direct filter, and its model-based rival.

The system is the explicit-Euler discretization (4.26) of the Lorenz equations,

.. math::

    x^1_{k+1} &= (1 - \\tau\\sigma)x^1_k + \\tau\\sigma x^2_k,\\\\
    x^2_{k+1} &= (1 - \\tau)x^2_k - \\tau x^1_k x^3_k + \\tau\\rho x^1_k,\\\\
    x^3_{k+1} &= (1 - \\tau\\beta)x^3_k + \\tau x^1_k x^2_k,

measured by :math:`y_k = x^1_k + v_k` (4.26d); the desired variable :math:`z_k = x^2_k x^3_k + e_k`
(4.26e) is measured only on the identification set. The direct filter (4.31)-(4.35) is a
one-hidden-layer network on the last ``n`` outputs :math:`Y_k = [y_k, \\dots, y_{k-n+1}]`:

.. math::

    \\hat z_k = \\sum_{i=1}^r \\alpha_i \\tanh(\\beta_i^\\top Y_k - \\lambda_i) + \\zeta .

The thesis prints the activation as :math:`\\sigma(x) = 2/(1 + e^{-2x})` (4.36), which is
:math:`1 + \\tanh(x)`; the constant shifts only the output bias,
:math:`\\sum\\alpha_i\\sigma(\\cdot) + \\zeta = \\sum\\alpha_i\\tanh(\\cdot) + (\\zeta + \\sum\\alpha_i)`, so the two
networks describe the same functions (MATLAB's ``tansig`` is :math:`2/(1 + e^{-2x}) - 1 = \\tanh`).

The model-based alternative is an extended Kalman filter that knows (4.26) and estimates
:math:`z_k` as :math:`\\hat x^2_{k|k}\\hat x^3_{k|k}`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.direct.levenberg import OPTIMALITY_TOL, levenberg_marquardt
from ddfilter_lite.engine.backends import one_blas_thread, run_tasks

__all__ = ["LORENZ_PARAMETERS", "LorenzData", "lorenz_step", "simulate_lorenz", "lag_matrix", "scan_lags", "Network",
           "fit_network", "select_network", "ekf_lorenz"]

#: tau, sigma, rho, beta of Fig. 4.4.
LORENZ_PARAMETERS = {"tau": 0.01, "sigma": 10.0, "rho": 28.0, "beta": 8.0 / 3.0}


def lorenz_step(x, tau=0.01, sigma=10.0, rho=28.0, beta=8.0 / 3.0):
    """One step of (4.26a)-(4.26c); ``x`` has shape (3,) or (..., 3).

    Examples
    --------
    The origin is a fixed point of (4.26):

    >>> import numpy as np
    >>> print(lorenz_step(np.zeros(3)) + 0.0, lorenz_step(np.ones((5, 3))).shape)
    [0. 0. 0.] (5, 3)
    """
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    return np.stack([(1 - tau * sigma) * x1 + tau * sigma * x2,
                     (1 - tau) * x2 - tau * x1 * x3 + tau * rho * x1,
                     (1 - tau * beta) * x3 + tau * x1 * x2], axis=-1)


@dataclass(frozen=True)
class LorenzData:
    """A simulated record: states ``x`` (N, 3), output ``y`` (N,), desired ``z`` (N,), noise-free ``z_true``.

    Examples
    --------
    >>> import numpy as np
    >>> d = simulate_lorenz(50, np.random.default_rng(0), burn_in=100)
    >>> d.x.shape, d.y.shape, d.z.shape, bool(np.allclose(d.z_true, d.x[:, 1] * d.x[:, 2]))
    ((50, 3), (50,), (50,), True)
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    z_true: np.ndarray


def simulate_lorenz(n, rng, x0=(1.0, 1.0, 1.0), burn_in=1000, sd_v=0.02, sd_e=20.0, **params):
    """Simulate (4.26) for ``n`` samples after ``burn_in`` discarded steps from ``x0``.

    Noise: :math:`v_k \\sim N(0, 0.02^2)` (4.27), :math:`e_k \\sim N(0, 20^2)` (4.28).

    Examples
    --------
    The output is the first state with noise of standard deviation ``sd_v``:

    >>> import numpy as np
    >>> d = simulate_lorenz(2000, np.random.default_rng(0), burn_in=100)
    >>> round(float(np.std(d.y - d.x[:, 0])), 3), round(float(np.std(d.z - d.z_true)), 0)
    (0.02, 20.0)
    """
    n, burn_in = int(n), int(burn_in)
    if n < 1 or burn_in < 0:
        raise ValueError(f"n must be positive and burn_in non-negative; got n = {n}, burn_in = {burn_in}")
    p = {**LORENZ_PARAMETERS, **params}
    x = np.asarray(x0, dtype=float)
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise ValueError(f"x0 must be a finite vector of shape (3,); got {x0!r}")
    for _ in range(burn_in):
        x = lorenz_step(x, **p)
    xs = np.empty((n, 3))
    for k in range(n):
        xs[k] = x
        x = lorenz_step(x, **p)
    z_true = xs[:, 1] * xs[:, 2]
    return LorenzData(xs, xs[:, 0] + sd_v * rng.standard_normal(n), z_true + sd_e * rng.standard_normal(n), z_true)


def lag_matrix(y, n_lags):
    """Rows :math:`Y_k = [y_k, y_{k-1}, \\dots, y_{k-n+1}]` for ``k = n-1 .. N-1``, shape (N - n + 1, n) (4.33).

    Examples
    --------
    >>> print(lag_matrix([1.0, 2.0, 3.0, 4.0], 2))
    [[2. 1.]
     [3. 2.]
     [4. 3.]]
    """
    y = np.asarray(y, dtype=float)
    n_lags = int(n_lags)
    if y.ndim != 1 or y.size < n_lags or n_lags < 1:
        raise ValueError(f"y must be 1-D with at least n_lags = {n_lags} samples; got shape {y.shape}")
    return np.column_stack([y[n_lags - 1 - j: y.size - j] for j in range(n_lags)])


@dataclass(frozen=True)
class Network:
    """A one-hidden-layer tanh network with input and output standardization (Eq. 4.35).

    ``params`` = ``[alpha (r), beta (r x n, row-major), lambda (r), zeta]`` act on standardized
    inputs :math:`(Y - \\mu_Y)/s_Y` and give a standardized output rescaled by ``(mu_z, s_z)``.

    Examples
    --------
    >>> import numpy as np
    >>> Network.n_params(3, 2)  # alpha (3), beta (3 x 2), lambda (3), zeta
    13
    >>> X = np.random.default_rng(0).normal(size=(100, 2))
    >>> net, rep = fit_network(X, X[:, 0] - X[:, 1], r=2, rng=np.random.default_rng(1), restarts=1, max_nfev=50,
    ...                        holdout=0.0)
    >>> net(X).shape, net.r, net.n_inputs
    ((100,), 2, 2)
    """

    params: np.ndarray
    r: int
    n_inputs: int
    mu_in: np.ndarray
    sd_in: np.ndarray
    mu_out: float
    sd_out: float

    @staticmethod
    def n_params(r, n_inputs):
        return r * (n_inputs + 2) + 1

    def _split(self, params=None):
        p = self.params if params is None else params
        r, n = self.r, self.n_inputs
        return p[:r], p[r:r + r * n].reshape(r, n), p[r + r * n:2 * r + r * n], p[-1]

    def standardized(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_inputs:
            raise ValueError(f"inputs must have shape (N, {self.n_inputs}); got {X.shape}")
        return (X - self.mu_in) / self.sd_in

    def hidden(self, Xs, params=None):
        """The hidden layer :math:`\\tanh(\\beta_i^\\top Y_k - \\lambda_i)` for standardized inputs ``Xs``, shape (N, r)."""
        _, beta, lam, _ = self._split(params)
        return np.tanh(Xs @ beta.T - lam)

    def raw_output(self, Xs, params=None, h=None):
        """Standardized output for standardized inputs ``Xs`` (``h``: their :meth:`hidden` layer, if known)."""
        alpha, _, _, zeta = self._split(params)
        return (self.hidden(Xs, params) if h is None else h) @ alpha + zeta

    def jacobian(self, Xs, params=None, h=None):
        """Exact derivative of :meth:`raw_output` with respect to the parameters, shape (N, n_params).

        ``h``, when given, is the :meth:`hidden` layer of ``Xs`` at ``params`` (not computed again).
        """
        alpha = self._split(params)[0]
        h = self.hidden(Xs, params) if h is None else h  # (N, r)
        g = (1 - h**2) * alpha  # d output / d pre-activation
        # columns [h, g_i x_j (i-major), -g, 1], written in one compiled pass
        return _network_jacobian(h, g, np.ascontiguousarray(Xs, dtype=float))

    def __call__(self, X):
        """:math:`\\hat z` for raw regressors ``X`` of shape (N, n_inputs)."""
        return self.mu_out + self.sd_out * self.raw_output(self.standardized(X))


@njit(cache=True, nogil=True)
def _network_jacobian(h, g, Xs):  # pragma: no cover - compiled; tested against finite differences and the broadcast
    N, r = h.shape
    n = Xs.shape[1]
    J = np.empty((N, r * (n + 2) + 1))
    for k in range(N):
        for i in range(r):
            J[k, i] = h[k, i]
            gi = g[k, i]
            for j in range(n):
                J[k, r + i * n + j] = gi * Xs[k, j]
            J[k, r + r * n + i] = -gi
        J[k, r * (n + 2)] = 1.0
    return J


def fit_network(X, z, r, rng, restarts=3, max_nfev=1000, holdout=0.2, patience=10, gtol=OPTIMALITY_TOL):
    """Train a network by Levenberg-Marquardt with the exact Jacobian, to a stated stop.

    Inputs and output are standardized on the training data. With ``holdout > 0`` the last
    ``holdout`` fraction of the rows (in time order: a contiguous tail of the identification
    set, never the validation set) is held out, the network is trained on the rest and
    training stops early when the held-out mean squared error has not improved for
    ``patience`` accepted steps; the parameters with the lowest held-out error are kept.
    Every restart ends in one of the stops of
    :func:`~ddfilter_lite.direct.levenberg.levenberg_marquardt`: ``"converged"`` (relative offset
    at most ``gtol``), ``"early stop"``, ``"cap"`` (``max_nfev`` evaluations) or ``"stalled"``.
    Of ``restarts`` seeded random starts the one with the lowest held-out error (training
    error when ``holdout = 0``) is kept.

    Returns
    -------
    Network, dict
        The network and a report: ``costs`` (training MSE per restart), ``holdout_mse``,
        ``stops`` (how each restart stopped), ``stop`` (how the kept one stopped), ``nfev``
        (total evaluations) and ``optimality`` (relative offset of the kept one).

    Examples
    --------
    A smooth target of two regressors is learnt to a small error:

    >>> import numpy as np
    >>> X = np.random.default_rng(0).uniform(-1, 1, size=(400, 2))
    >>> z = np.tanh(X[:, 0] + 0.5 * X[:, 1])
    >>> net, rep = fit_network(X, z, r=2, rng=np.random.default_rng(1), restarts=2)
    >>> bool(np.mean((net(X) - z) ** 2) < 1e-4), sorted(rep)[:3]
    (True, ['costs', 'holdout_mse', 'nfev'])
    """
    X = np.asarray(X, dtype=float)
    z = np.asarray(z, dtype=float)
    if X.ndim != 2 or z.shape != (X.shape[0],):
        raise ValueError(f"X must have shape (N, n) and z shape (N,); got {X.shape} and {z.shape}")
    _checks.finite(X, "X")
    _checks.finite(z, "z")
    if not 0 <= holdout < 0.5:
        raise ValueError(f"holdout must be in [0, 0.5) (a fraction of the identification rows); got {holdout}")
    r, n = int(r), X.shape[1]
    p = Network.n_params(r, n)
    n_fit = X.shape[0] - int(round(holdout * X.shape[0]))
    if n_fit <= p:
        raise ValueError(f"too few samples ({n_fit}) for a network with {p} parameters")
    Xf, zf = X[:n_fit], z[:n_fit]
    sd_in = Xf.std(axis=0)
    sd_in[sd_in == 0] = 1.0
    template = Network(np.zeros(p), r, n, Xf.mean(axis=0), sd_in, float(zf.mean()), float(zf.std() or 1.0))
    Xs = template.standardized(Xf)
    target = (zf - template.mu_out) / template.sd_out
    Xh = template.standardized(X[n_fit:])
    target_h = (z[n_fit:] - template.mu_out) / template.sd_out

    last = {}   # the hidden layer and residuals of the last point: the solver asks for the Jacobian
                # at the trial point it has just accepted, whose tanh layer is the costly part

    def fun(q, jac):
        key = q.tobytes()
        if last.get("key") != key:
            h = template.hidden(Xs, q)
            last.update(key=key, h=h, res=template.raw_output(Xs, q, h=h) - target)
        res = last["res"]
        return (res, template.jacobian(Xs, q, h=last["h"])) if jac else res

    best, costs, held, stops, nfev = None, [], [], [], 0
    with one_blas_thread():   # the same bits wherever it is trained (levenberg's module docstring)
        for _ in range(int(restarts)):
            start = np.concatenate([rng.normal(0, 1 / np.sqrt(r), r), rng.normal(0, 1 / np.sqrt(n), r * n),
                                    rng.normal(0, 1, r), [0.0]])
            track = {"best": np.inf, "x": start, "since": 0}

            def callback(q, cost, track=track):
                mse = float(np.mean((template.raw_output(Xh, q) - target_h) ** 2))
                if mse < track["best"]:
                    track.update(best=mse, x=q.copy(), since=0)
                else:
                    track["since"] += 1
                return track["since"] >= patience

            sol = levenberg_marquardt(fun, start, gtol=gtol, max_nfev=max_nfev, normal_equations=True,
                                      callback=callback if n_fit < X.shape[0] else None)
            if n_fit < X.shape[0]:
                callback(sol.x, sol.cost)  # the last iterate competes too
                x, h = track["x"], track["best"]
            else:
                x, h = sol.x, float(np.mean(sol.residuals**2))
            stop = "early stop" if sol.status == "stopped" else sol.status
            costs.append(float(np.mean((template.raw_output(Xs, x) - target) ** 2)))
            held.append(h)
            stops.append(stop)
            nfev += int(sol.nfev)
            if best is None or h < best[0]:
                best = (h, x, stop, sol.optimality)
    net = Network(best[1], r, n, template.mu_in, template.sd_in, template.mu_out, template.sd_out)
    return net, {"costs": costs, "holdout_mse": held, "stops": stops, "stop": best[2], "nfev": nfev,
                 "optimality": best[3]}


def ekf_lorenz(y, sd_v=0.02, q=1e-4, x0=None, P0=None, **params):
    """Extended Kalman filter for (4.26) from the outputs ``y``; returns :math:`\\hat x_{k|k}` (N, 3).

    ``q`` is a small process-noise variance per state: the model has no process noise, but
    a filter needs some to keep tracking a chaotic system under linearization error.

    Examples
    --------
    From the noisy first state alone, the filter tracks all three states:

    >>> import numpy as np
    >>> d = simulate_lorenz(1000, np.random.default_rng(0), burn_in=100)
    >>> x_hat = ekf_lorenz(d.y)
    >>> x_hat.shape, bool(np.sqrt(np.mean((x_hat[500:] - d.x[500:]) ** 2)) < 1.0)
    ((1000, 3), True)
    """
    p = {**LORENZ_PARAMETERS, **params}
    tau, sigma, rho, beta = p["tau"], p["sigma"], p["rho"], p["beta"]
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or not np.all(np.isfinite(y)):
        raise ValueError(f"y must be a finite 1-D array; got shape {y.shape}")
    x = np.array([y[0], 0.0, 0.0]) if x0 is None else np.asarray(x0, dtype=float)
    P = np.diag([sd_v**2, 100.0, 100.0]) if P0 is None else np.asarray(P0, dtype=float)
    Q = q * np.eye(3)
    R = sd_v**2
    out = np.empty((y.size, 3))
    H = np.array([1.0, 0.0, 0.0])
    for k in range(y.size):
        S = P[0, 0] + R  # correct with y_k = x1 + v
        K = P[:, 0] / S
        x = x + K * (y[k] - x[0])
        IKH = np.eye(3) - np.outer(K, H)
        P = IKH @ P @ IKH.T + R * np.outer(K, K)
        out[k] = x
        x1, x2, x3 = x
        F = np.array([[1 - tau * sigma, tau * sigma, 0.0],
                      [tau * (rho - x3), 1 - tau, -tau * x1],
                      [tau * x2, tau * x1, 1 - tau * beta]])
        x = lorenz_step(x, **p)
        P = F @ P @ F.T + Q
    return out


def _at(i, fn, args):
    """``(i, fn(*args))``: a worker's result with its position (workers finish in any order)."""
    return i, fn(*args)


def _fit_one(X_id, z_id, X_vl, z_vl, r, seed, restarts, max_nfev, holdout, patience):
    with one_blas_thread():
        net, rep = fit_network(X_id, z_id, r, np.random.default_rng(seed), restarts=restarts, max_nfev=max_nfev,
                               holdout=holdout, patience=patience)
        return r, net, float(np.mean((net(X_vl) - z_vl) ** 2)), rep


def select_network(X_id, z_id, X_vl, z_vl, rs=range(2, 16), seed=0, restarts=2, max_nfev=1000, n_workers=1,
                   holdout=0.2, patience=10):
    """Train one network per ``r`` and select the one with the lowest validation MSE (Section 4.2.5).

    Each network is trained by :func:`fit_network` on the identification rows only, with early
    stopping on their held-out tail (``holdout``, ``patience``); the validation rows choose
    ``r`` and nothing else. The report of each ``r`` says how its network stopped
    (``rep["stop"]``: converged, early stop, cap or stalled).

    Each ``r`` gets its own seeded generator, child ``r`` of ``SeedSequence(seed)`` (spawn key
    ``(r,)``), so a network's starts depend on ``seed`` and its ``r`` alone: the result does not
    depend on ``n_workers``, nor on which other ``r`` are in ``rs`` (``rs=[8]`` trains the network
    that ``rs=range(2, 16)`` trains for ``r = 8``).

    Returns
    -------
    best : Network
    table : dict
        ``r -> (validation MSE, training report)``.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).uniform(-1, 1, size=(300, 2))
    >>> z = np.tanh(2 * X[:, 0]) * X[:, 1]
    >>> best, table = select_network(X[:200], z[:200], X[200:], z[200:], rs=[1, 4], restarts=1, max_nfev=200)
    >>> sorted(table), best.r == min(table, key=lambda r: table[r][0])
    ([1, 4], True)
    """
    rs = [int(r) for r in rs]
    if not rs or min(rs) < 1:
        raise ValueError(f"rs must list at least one neuron count, each at least 1; got {rs}")
    n_workers = _checks.worker_count(n_workers)
    root = np.random.SeedSequence(seed)
    # child r (what root.spawn(r + 1)[r] would give), not the child at r's place in rs
    seeds = {r: np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, r)) for r in rs}
    args = [(X_id, z_id, X_vl, z_vl, r, seeds[r], restarts, max_nfev, holdout, patience) for r in rs]
    if n_workers == 1:
        fits = [_fit_one(*a) for a in args]
    else:  # the largest networks (the longest fits) first, so that no worker is left with one at the end
        order = sorted(range(len(args)), key=lambda i: -rs[i])
        fits = [None] * len(args)
        for i, fit in run_tasks(_at, ((i, _fit_one, args[i]) for i in order), n_workers):
            fits[i] = fit
    table = {r: (mse, rep) for r, _, mse, rep in fits}
    best_r = min(table, key=lambda r: table[r][0])
    best = next(net for r, net, _, _ in fits if r == best_r)
    return best, table


def _scan_lags_one(data, n_id, n, r, seed, restarts, max_nfev):
    X, o = lag_matrix(data.y, n), n - 1  # row j of X is time k = j + o; the same validation times k >= N_ID
    c = n_id - o
    z, z_true = data.z[o:], data.z_true[o:]
    net, _ = select_network(X[:c], z[:c], X[c:], z[c:], rs=[r], seed=seed, restarts=restarts, max_nfev=max_nfev)
    z_hat = net(X[c:])
    return (n, r, float(np.sqrt(np.mean((z_hat - z[c:]) ** 2))), float(np.sqrt(np.mean((z_hat - z_true[c:]) ** 2))))


def scan_lags(data, n_id, lags, r, seed=0, restarts=2, max_nfev=1000, n_workers=1):
    """Validation RMSE of a network with ``r`` neurons for each number of output lags ``n`` in ``lags``.

    For each ``n`` the regressors are :func:`lag_matrix` ``(data.y, n)``; the network is trained
    on the identification rows (times before ``n_id``) by :func:`select_network` with ``rs=[r]``
    and the same ``seed`` for every ``n``, and scored on the validation rows (times ``n_id`` on).

    Parameters
    ----------
    data : LorenzData
    n_id : int
        First validation time.
    lags : sequence of int
    r : int
    seed, restarts, max_nfev
        As for :func:`select_network`.
    n_workers : int, default 1
        Worker processes (:func:`~ddfilter_lite.engine.backends.run_tasks`), one ``n`` each; the result does not depend on the count.

    Returns
    -------
    list of tuple
        ``(n, r, RMSE against the measured z, RMSE against the noise-free z)`` per ``n``, in the order of ``lags``.

    Examples
    --------
    >>> import numpy as np
    >>> d = simulate_lorenz(400, np.random.default_rng(0), burn_in=100)
    >>> rows = scan_lags(d, 300, [1, 2], r=2, restarts=1, max_nfev=20)
    >>> [row[:2] for row in rows], all(row[2] > 0 and row[3] > 0 for row in rows)
    ([(1, 2), (2, 2)], True)
    """
    lags = [int(n) for n in lags]
    n_workers = _checks.worker_count(n_workers)
    n_samples = len(data.y)
    for n in lags:   # n - 1 rows are lost to the lags; both sides must keep some
        if n < 1 or not n - 1 < int(n_id) < n_samples:
            raise ValueError(f"lags must be at least 1 with n - 1 < n_id < N = {n_samples}; got n = {n}, n_id = {n_id}")
    jobs = [(data, int(n_id), n, int(r), seed, restarts, max_nfev) for n in lags]
    if n_workers == 1:
        return [_scan_lags_one(*job) for job in jobs]
    rows = [None] * len(jobs)
    for i, row in run_tasks(_at, ((i, _scan_lags_one, job) for i, job in enumerate(jobs)), n_workers):
        rows[i] = row
    return rows
