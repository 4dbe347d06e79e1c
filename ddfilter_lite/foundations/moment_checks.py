"""Monte-Carlo checks of Chapter 3's moment statements, with Gaussian or non-Gaussian noise.

Three pieces of evidence for the claims ledger:

* :func:`simulate_many_noise` simulates Eq. (3.1) with noises and initial state of given
  means and covariances but a chosen shape (Gaussian, uniform or Laplace), so that Remark
  3.5 (the moment formulas (3.15)-(3.23) need only the first two moments) can be tested;
* :func:`moment_checks` divides each sample moment minus its formula by its Monte-Carlo
  standard error, either the Gaussian one (Isserlis' theorem) or the distribution-free one
  estimated from the draws themselves;
* :func:`conditional_mean_mse` compares, on Example 3.1 (``Y = X + N``, scalar), the
  mean-square error of the conditional mean ``E[X | Y]`` (3.26) with that of other
  estimators.
"""

from __future__ import annotations

import numpy as np

from ddfilter_lite.foundations.gaussian import transition_matrix
from ddfilter_lite.foundations.models import _check_steps, check_input, check_model, propagate_moments
from ddfilter_lite.foundations.sampling import covariance_standard_error, mean_standard_error, standardized_error

__all__ = ["NOISE_SHAPES", "simulate_many_noise", "moment_checks", "conditional_mean_mse"]

NOISE_SHAPES = ("gaussian", "uniform", "laplace")
"""Shapes of the unit-variance draws that :func:`simulate_many_noise` scales to each covariance."""


def _unit_draws(shape, size, rng):
    if shape == "gaussian":
        return rng.standard_normal(size)
    if shape == "uniform":
        return rng.uniform(-np.sqrt(3.0), np.sqrt(3.0), size)       # variance 1
    return rng.laplace(0.0, 1.0 / np.sqrt(2.0), size)              # variance 2 b^2 = 1


def _noise(cov, size, rng, shape):
    lam, V = np.linalg.eigh(cov)
    root = V * np.sqrt(np.clip(lam, 0.0, None))
    return _unit_draws(shape, size + (cov.shape[-1],), rng) @ root.T


def simulate_many_noise(model, n, n_runs, rng, u=None, noise="laplace"):
    """Simulate ``n_runs`` trajectories of Eq. (3.1) with noise of a chosen shape (Remark 3.5).

    ``x0 - x0_mean``, ``w_k`` and ``v_k`` are ``S^(1/2) e`` with ``S`` the model's ``P0``, ``Q``,
    ``R`` and ``e`` independent unit-variance draws of the shape ``noise``: the means and
    covariances are those of the Gaussian model, the distributions are not.

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``.
    n, n_runs : int
        Samples per trajectory and number of trajectories (``n_runs >= 2``).
    rng : numpy.random.Generator
    u : array_like, shape (n, nu), optional
    noise : {"gaussian", "uniform", "laplace"}, default "laplace"

    Returns
    -------
    x : ndarray, shape (n_runs, n, nx)
    y : ndarray, shape (n_runs, n, ny)

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace.
    ValueError
        For an unknown ``noise``, ``n_runs < 2``, a bad ``n`` or ``u``, or a model without
        initial condition.

    Examples
    --------
    Uniform noise with the model's covariances: ``Var(y_0) = P0 + R = 2``, and the noise is bounded.

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.5]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> x, y = simulate_many_noise(model, 2, 20000, np.random.default_rng(0), noise="uniform")
    >>> round(float(y[:, 0, 0].var()), 1), bool(np.abs(x[:, 0, 0]).max() <= 3 ** 0.5)
    (2.0, True)
    """
    check_model(model)
    if noise not in NOISE_SHAPES:
        raise ValueError(f"noise must be one of {NOISE_SHAPES}; got {noise!r}")
    n = _check_steps(model, n)
    u = check_input(u, n, model.nu)
    n_runs = int(n_runs)
    if n_runs < 2:
        raise ValueError(f"n_runs must be at least 2; got {n_runs}")
    x0_mean, P0 = model.require_initial()
    x = np.empty((n_runs, n, model.nx))
    y = np.empty((n_runs, n, model.ny))
    xk = x0_mean + _noise(P0, (n_runs,), rng, noise)
    for k in range(n):
        A, B, C, D, G, Q, R = model.at(k)
        x[:, k] = xk
        y[:, k] = xk @ C.T + u[k] @ D.T + _noise(R, (n_runs,), rng, noise)
        xk = xk @ A.T + u[k] @ B.T + _noise(Q, (n_runs,), rng, noise) @ G.T
    return x, y


def _empirical_cov_se(a, b):
    """Distribution-free standard errors of the sample cross-covariance of draws ``a`` (r, i) and ``b`` (r, j)."""
    prod = (a - a.mean(0))[:, :, None] * (b - b.mean(0))[:, None, :]
    return prod.std(axis=0, ddof=1) / np.sqrt(a.shape[0])


def _empirical_mean_se(a):
    return a.std(axis=0, ddof=1) / np.sqrt(a.shape[0])


def moment_checks(model, xs, ys, u=None, pairs=((5, 2), (12, 4), (24, 20)), standard_errors="gaussian"):
    """Standardized errors of the sample moments against Eqs. (3.15)-(3.23).

    Parameters
    ----------
    model : LinearStateSpace
    xs, ys : ndarray, shapes (n_runs, N, nx) and (n_runs, N, ny)
        Simulated trajectories (e.g. from :func:`simulate_many_noise`).
    u : array_like, shape (N, nu), optional
    pairs : sequence of (k, l) with k > l
        Times of the cross-covariances (3.22)-(3.23).
    standard_errors : {"gaussian", "empirical"}
        ``"gaussian"``: the theoretical standard errors of Gaussian draws (Isserlis' theorem);
        ``"empirical"``: the standard errors estimated from the draws, valid for any noise shape.

    Returns
    -------
    dict
        Moment name (with its equation) -> array of standardized errors, each roughly
        standard normal when the formulas hold: means (3.15), (3.16), covariances (3.18d),
        (3.19d), and per pair the cross-covariances (3.22b), (3.23b).

    Raises
    ------
    ValueError
        For an unknown ``standard_errors``, shapes of ``xs`` and ``ys`` that do not match the
        model, or a pair without ``0 <= l < k < N``.

    Examples
    --------
    Laplace noise keeps every moment formula; with distribution-free standard errors the
    standardized errors stay small:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.5]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> x, y = simulate_many_noise(model, 4, 5000, np.random.default_rng(0), noise="laplace")
    >>> z = moment_checks(model, x, y, pairs=((3, 1),), standard_errors="empirical")
    >>> list(z)[:2]
    ['state means (3.15)', 'output means (3.16)']
    >>> worst = max(float(np.abs(v).max()) for v in z.values())
    >>> worst < 4.0
    True
    """
    if standard_errors not in ("gaussian", "empirical"):
        raise ValueError(f"standard_errors must be 'gaussian' or 'empirical'; got {standard_errors!r}")
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    if xs.ndim != 3 or xs.shape[2] != model.nx or ys.shape != xs.shape[:2] + (model.ny,):
        raise ValueError(f"xs and ys must have shapes (n_runs, N, {model.nx}) and (n_runs, N, {model.ny}); "
                         f"got {xs.shape} and {ys.shape}")
    n_runs, n = xs.shape[:2]
    for k, l in pairs:
        if not 0 <= l < k < n:
            raise ValueError(f"each pair (k, l) needs 0 <= l < k < N = {n}; got {(k, l)}")
    theory = propagate_moments(model, n, u)
    emp = standard_errors == "empirical"

    def cov(a, b):
        return np.einsum("rki,rkj->kij", a - a.mean(0), b - b.mean(0)) / (n_runs - 1)

    def cov_se(a, b, Saa, Sbb, Sab):
        if emp:
            return np.stack([_empirical_cov_se(a[:, k], b[:, k]) for k in range(a.shape[1])])
        return covariance_standard_error(Saa, Sbb, Sab, n_runs)

    out = {
        "state means (3.15)": standardized_error(xs.mean(0), theory["x_mean"],
                                                 _empirical_mean_se(xs) if emp else mean_standard_error(theory["P"], n_runs)),
        "output means (3.16)": standardized_error(ys.mean(0), theory["y_mean"],
                                                  _empirical_mean_se(ys) if emp else mean_standard_error(theory["Vy"], n_runs)),
        "state covariances (3.18d)": standardized_error(cov(xs, xs), theory["P"],
                                                        cov_se(xs, xs, theory["P"], theory["P"], theory["P"])),
        "output covariances (3.19d)": standardized_error(cov(ys, ys), theory["Vy"],
                                                         cov_se(ys, ys, theory["Vy"], theory["Vy"], theory["Vy"])),
    }
    for k, l in pairs:
        Pkl = transition_matrix(model, k, l) @ theory["P"][l]              # (3.22b)
        C = model.at(k)[2]
        Vkl = C @ Pkl @ model.at(l)[2].T                                    # (3.23b), k > l
        for name, a, b, S, Sa, Sb in ((f"state cross-covariance (3.22), k={k}, l={l}", xs, xs, Pkl,
                                       theory["P"][k], theory["P"][l]),
                                      (f"output cross-covariance (3.23), k={k}, l={l}", ys, ys, Vkl,
                                       theory["Vy"][k], theory["Vy"][l])):
            sample = (a[:, k] - a[:, k].mean(0)).T @ (b[:, l] - b[:, l].mean(0)) / (n_runs - 1)
            se = _empirical_cov_se(a[:, k], b[:, l]) if emp else covariance_standard_error(Sa, Sb, S, n_runs)
            out[name] = standardized_error(sample, S, se)
    return out


def conditional_mean_mse(var_x, var_n, n_draws, rng):
    """Mean-square errors of estimators of ``X`` from ``Y = X + N`` (Example 3.1, scalar, zero means).

    The conditional mean is ``E[X | Y] = g Y`` with ``g = var_x / (var_x + var_n)`` (Example 3.1,
    Eqs. 3.27-3.29), of mean-square error ``g var_n``, the least of any estimator (3.26). It is compared with the reading itself (``Y``), the prior
    mean (``0``), linear estimators whose gain is 20 % off (``0.8 g Y`` and ``1.2 g Y``), and a
    nonlinear one (``g Y`` clipped at one prior standard deviation). All are evaluated on the
    same ``n_draws`` draws.

    Returns
    -------
    mse : dict
        Estimator name -> Monte-Carlo mean-square error; ``"conditional mean"`` is one of them.
    se : dict
        Estimator name -> standard error of the *difference* of its MSE from the conditional mean's
        (zero for the conditional mean itself).
    exact : float
        The closed-form MSE ``g var_n`` of the conditional mean.

    Raises
    ------
    ValueError
        For a variance that is not positive and finite, or ``n_draws < 2``.

    Examples
    --------
    With unit variances the gain is 1/2 and the conditional mean's MSE is 1/2, the least of all:

    >>> import numpy as np
    >>> mse, se, exact = conditional_mean_mse(1.0, 1.0, 20000, np.random.default_rng(0))
    >>> exact, round(mse["conditional mean"], 2), min(mse, key=mse.get)
    (0.5, 0.5, 'conditional mean')
    """
    for name, v in (("var_x", var_x), ("var_n", var_n)):
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{name} must be a positive finite variance; got {v!r}")
    n_draws = int(n_draws)
    if n_draws < 2:
        raise ValueError(f"n_draws must be at least 2; got {n_draws}")
    x = rng.normal(0.0, np.sqrt(var_x), n_draws)
    y = x + rng.normal(0.0, np.sqrt(var_n), n_draws)
    g = var_x / (var_x + var_n)
    estimates = {
        "conditional mean": g * y,
        "the reading": y,
        "the prior mean": np.zeros_like(y),
        "gain 20 % too small": 0.8 * g * y,
        "gain 20 % too large": 1.2 * g * y,
        "clipped conditional mean": np.clip(g * y, -np.sqrt(var_x), np.sqrt(var_x)),
    }
    sq = {name: (e - x) ** 2 for name, e in estimates.items()}
    best = sq["conditional mean"]
    mse = {name: float(s.mean()) for name, s in sq.items()}
    se = {name: float((s - best).std(ddof=1) / np.sqrt(n_draws)) for name, s in sq.items()}
    return mse, se, float(g * var_n)
