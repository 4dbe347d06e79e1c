"""The computations behind ledger rows of Chapters 2-4 that no figure function holds: each keeps one claim's
evidence to one call from its chapter's notebook.

- :func:`whiteness_replicas` -- Section 1.3: the portmanteau p-values of the innovations of the right filter and
  of a mistuned one, record by record;
- :func:`output_whiteness_replicas` -- Remark 3.4: the portmanteau p-values of the outputs themselves, record by
  record;
- :func:`between_share` -- Section 2.1: how often the truth lies between two readings whose errors are as likely
  above as below;
- :func:`rate_change_errors` -- Section 2.1: a g-h filter with a fixed rate on a weight whose rate changes,
  beside one that learns the rate;
- :func:`gains_out_of_sample` -- Section 2.1: the gains (4/10, 1/3) of Algorithm 2.2 against a pair tuned on
  other simulated records, scored on fresh ones;
- :func:`mismatched_gains` -- Section 2.2: the gains best for one tracking problem used on another;
- :func:`transition_form_z` -- Eqs. (3.20)-(3.21): the means written through the transition matrix, against
  sample means of simulated trajectories;
- :func:`markov_checks` -- Remarks 3.3-3.4: the state process is Markov, the output process is not, read off
  the joint Gaussian of the stacked model;
- :func:`hankel_check` -- Eqs. (4.5)-(4.6): the Hankel matrix of the Markov parameters factors into the
  observability and controllability matrices, with rank n_x for a minimal system;
- :func:`pem_convergence` and :func:`ar1_efficiency` -- Section 4.2.2: a prediction-error (least-squares) fit
  tends to the best model of its family, (4.15)-(4.16), and is asymptotically efficient;
- :func:`fir_class_check` -- Section 4.2.5: within a class of finite-memory linear filters, the filter fitted
  directly to data reaches the class's minimum variance, whatever error a model of the system would carry.

Random draws come only from the ``rng`` a caller passes.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import scipy.linalg as sla

from ddfilter_lite.comparison.paired import paired_difference
from ddfilter_lite.direct.residuals import whiteness_test
from ddfilter_lite.foundations import gh, scenarios
from ddfilter_lite.foundations.gaussian import stacked_moments, transition_matrix
from ddfilter_lite.foundations.kalman import kalman_filter_many
from ddfilter_lite.foundations.models import check_input, propagate_moments, simulate, simulate_many, stationary_initial
from ddfilter_lite.foundations.sampling import mean_standard_error, standardized_error

__all__ = ["whiteness_replicas", "output_whiteness_replicas", "p_share", "between_share", "rate_change_errors", "gains_out_of_sample", "mismatched_gains", "transition_form_z", "markov_checks", "hankel_check", "pem_convergence", "ar1_efficiency", "fir_class_check"]


def _quiet_gh(z, **kw):
    """:func:`gh.gh_filter` with the edge-of-region warning of h = 0 silenced (the caller chose it)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gh.GainRegionWarning)
        return gh.gh_filter(z, **kw)


def _innovations(model, y):
    """Innovations ``y_k - C x_(k|k-1)`` of the Kalman filter of ``model`` on records ``y`` (R, N, ny), no input."""
    x_filt, _ = kalman_filter_many(model, y)
    x0, _ = model.require_initial()
    x_pred = np.concatenate([np.broadcast_to(x0, (y.shape[0], 1, model.nx)), x_filt[:, :-1] @ model.A.T], axis=1)
    return y - x_pred @ model.C.T


def whiteness_replicas(truth, wrong, n, n_records, max_lag, rng):
    """Portmanteau p-values (:func:`~ddfilter_lite.direct.residuals.whiteness_test`) of the innovations of the
    Kalman filter of ``truth`` and of the one of the mistuned ``wrong`` model, on ``n_records`` records of ``n``
    samples simulated from ``truth`` (time-invariant models without input, scalar output).

    Returns
    -------
    dict
        ``"right"`` and ``"wrong"`` -> arrays of ``n_records`` p-values (first output).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> t = LinearStateSpace(A=[[0.95]], C=[[1.0]], Q=[[1.0]], R=[[4.0]], x0_mean=[0.0], P0=[[10.0]])
    >>> w = LinearStateSpace(A=[[0.95]], C=[[1.0]], Q=[[1.0]], R=[[0.4]], x0_mean=[0.0], P0=[[10.0]])
    >>> p = whiteness_replicas(t, w, 2000, 20, 20, np.random.default_rng(0))
    >>> bool(np.mean(p["right"] >= 0.01) > 0.8), bool(np.mean(p["wrong"] < 0.01) > 0.8)
    (True, True)
    """
    _, ys = simulate_many(truth, n, n_records, rng)
    return {name: np.array([whiteness_test(e, max_lag=max_lag).p_value[0] for e in _innovations(model, ys)])
            for name, model in (("right", truth), ("wrong", wrong))}


def output_whiteness_replicas(model, n, n_records, max_lag, rng):
    """Portmanteau p-values of each output of ``model`` itself (not of a filter's innovations) on ``n_records``
    simulated records of ``n`` samples, with the input held at zero so that only the white noises drive the
    outputs.

    Returns
    -------
    ndarray, shape (n_records, ny)

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> m = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> p = output_whiteness_replicas(m, 500, 10, 10, np.random.default_rng(0))
    >>> p.shape, bool(np.all(p < 0.01))
    ((10, 1), True)
    """
    _, ys = simulate_many(model, n, n_records, rng, u=np.zeros((n, model.nu)))
    return np.array([whiteness_test(y, max_lag=max_lag).p_value for y in ys])


def p_share(p, alpha, rejected):
    """The evidence of a replica-share rule from per-record p-values: how many of the records are rejected at
    ``alpha`` (``rejected=True``; chance ``alpha`` for a correct model) or kept (``rejected=False``; chance
    ``1 - alpha``). ``p`` may be a mapping part -> p-values: the evidence is then given part by part.

    Examples
    --------
    >>> p_share([0.5, 0.002, 0.3, 0.04], 0.01, rejected=False)
    {'shows': 3, 'n': 4, 'chance': 0.99}
    >>> p_share([0.5, 0.002, 0.3, 0.04], 0.01, rejected=True)
    {'shows': 1, 'n': 4, 'chance': 0.01}
    >>> p_share({"y1": [0.001, 0.2], "y2": [0.001, 0.003]}, 0.01, rejected=True)["shows"]
    {'y1': 1, 'y2': 2}
    """
    if isinstance(p, Mapping):
        parts = {k: p_share(v, alpha, rejected) for k, v in p.items()}
        return {key: {k: v[key] for k, v in parts.items()} for key in ("shows", "n", "chance")}
    p = np.asarray(p, dtype=float)
    shows = int(np.sum(p < alpha)) if rejected else int(np.sum(p >= alpha))
    return {"shows": shows, "n": int(p.size), "chance": float(alpha if rejected else 1 - alpha)}

def between_share(n, rng, noises=("gaussian", "uniform")):
    """How often the truth lies strictly between two readings of it, each with an independent error of the same
    symmetric distribution (as likely above the truth as below).

    Returns
    -------
    dict
        Noise name -> ``{"shows": count, "n": n}``: the draws in which one reading is above the truth and the other
        below. For two independent errors symmetric about zero the chance is exactly one half (both above with
        chance 1/4, both below with chance 1/4).

    Raises
    ------
    ValueError
        For an unknown noise name.

    Examples
    --------
    >>> import numpy as np
    >>> out = between_share(100_000, np.random.default_rng(0))
    >>> {k: round(v["shows"] / v["n"], 2) for k, v in out.items()}
    {'gaussian': 0.5, 'uniform': 0.5}
    """
    draw = {"gaussian": lambda: rng.standard_normal((n, 2)), "uniform": lambda: rng.uniform(-1.0, 1.0, (n, 2)),
            "laplace": lambda: rng.laplace(size=(n, 2))}
    out = {}
    for name in noises:
        if name not in draw:
            raise ValueError(f"noise must be one of {sorted(draw)}; got {name!r}")
        e = draw[name]()
        out[name] = {"shows": int(np.sum(e[:, 0] * e[:, 1] < 0)), "n": int(n)}
    return out


def rate_change_errors(x0, rate_before, rate_after, change_day, n_days, g, h, dt=1.0):
    """Errors of two g-h filters on noise-free readings of a weight whose daily rate changes once.

    The weight starts at ``x0`` on day 0, grows by ``rate_before`` a day up to ``change_day`` and by
    ``rate_after`` after it; the readings are the weight itself (no noise), so every error is the filter's own.
    Both filters start from the true weight and the true initial rate: the *fixed-rate* filter (Algorithm 2.1,
    h = 0) keeps that rate; the *learned-rate* filter (Algorithm 2.2) corrects it with ``h``.

    Returns
    -------
    dict
        ``days`` (1..n_days), ``truth``, ``fixed`` and ``learned`` (absolute errors per day), ``final_fixed``,
        ``final_learned`` (last day's errors) and ``offset``, the fixed-rate filter's limiting error
        :math:`(1 - g)\\,|r_{after} - r_{before}|/g` (from :math:`e_k = (1 - g)(e_{k-1} + \\Delta r)`).

    Raises
    ------
    ValueError
        When ``change_day`` is not between 1 and ``n_days - 1``.

    Examples
    --------
    >>> out = rate_change_errors(70.0, 1.0, -1.0, 10, 60, g=0.4, h=1 / 3)
    >>> bool(out["fixed"][:10].max() < 1e-12), round(out["final_fixed"], 6), round(out["offset"], 6)
    (True, 3.0, 3.0)
    >>> bool(out["final_learned"] < 1e-4)
    True
    """
    if not 1 <= change_day < n_days:
        raise ValueError(f"change_day must lie in [1, n_days - 1] = [1, {n_days - 1}]; got {change_day}")
    days = np.arange(1, n_days + 1, dtype=float)
    rates = np.where(days <= change_day, rate_before, rate_after)
    truth = x0 + np.cumsum(rates) * dt
    fixed = _quiet_gh(truth, x0=x0, dx0=rate_before, g=g, h=0.0, dt=dt)
    learned = _quiet_gh(truth, x0=x0, dx0=rate_before, g=g, h=h, dt=dt)
    e_fixed, e_learned = np.abs(fixed.estimates - truth), np.abs(learned.estimates - truth)
    return {"days": days, "truth": truth, "fixed": e_fixed, "learned": e_learned,
            "final_fixed": float(e_fixed[-1]), "final_learned": float(e_learned[-1]),
            "offset": float((1 - g) * abs(rate_after - rate_before) * dt / g)}


def gains_out_of_sample(truth0, rate, noise_sd, n_days, pair, gs, hs, x0, dx0, n_train, n_test, rng, dt=1.0):
    """A fixed (g, h) pair against the pair tuned on other records of the same problem, scored on fresh ones.

    Records are ``n_days`` readings of a weight ``truth0 + rate * day`` with Gaussian noise of standard deviation
    ``noise_sd``. The tuned pair minimises the mean squared error over ``n_train`` records on the grid
    ``gs`` x ``hs`` (stable pairs only, :func:`gh.gh_rmse_grid`); both pairs then run on ``n_test`` new records,
    from the same start ``(x0, dx0)``.

    Returns
    -------
    dict
        ``tuned`` (g, h), ``rms_pair`` and ``rms_tuned`` (per test record), and ``diff``, the
        :func:`~ddfilter_lite.comparison.paired.paired_difference` of ``rms_pair - rms_tuned`` (above zero: the
        tuned pair does better out of sample).

    Examples
    --------
    A pair far from the tuned one loses on fresh records:

    >>> import numpy as np
    >>> out = gains_out_of_sample(70.0, 0.5, 1.0, 12, (0.05, 0.001), np.linspace(0.05, 1.5, 20),
    ...                           np.linspace(0.001, 1.0, 20), 70.0, 0.0, 40, 40, np.random.default_rng(1))
    >>> bool(out["diff"]["ci"][0] > 0)
    True
    """
    days = np.arange(1, n_days + 1, dtype=float) * dt
    truth = truth0 + rate * days

    def records(n):
        return truth + noise_sd * rng.standard_normal((n, n_days))

    train = records(n_train)
    mse = np.mean([gh.gh_rmse_grid(z, truth, gs, hs, x0=x0, dx0=dx0, dt=dt) ** 2 for z in train], axis=0)
    i, j = np.unravel_index(np.argmin(mse), mse.shape)
    tuned = (float(np.asarray(gs, dtype=float)[i]), float(np.asarray(hs, dtype=float)[j]))
    test = records(n_test)

    def rms(g, h):
        return np.array([np.sqrt(np.mean((_quiet_gh(z, x0=x0, dx0=dx0, g=g, h=h, dt=dt).estimates - truth) ** 2))
                         for z in test])

    rms_pair, rms_tuned = rms(*pair), rms(*tuned)
    return {"tuned": tuned, "rms_pair": rms_pair, "rms_tuned": rms_tuned,
            "diff": paired_difference(rms_pair, rms_tuned)}


SCENARIOS = (("train", 200, 1.0), ("ball", 40, 0.1), ("balloon", 200, 1.0))
"""The three tracking problems of Section 2.2 as Chapter 2's exercise simulates them: (kind, readings, time step)."""


def mismatched_gains(gs, hs, n_records, rng, scenarios_=SCENARIOS):
    """The (g, h) pair best for each tracking problem of Section 2.2, and what it costs on the others.

    Each problem is simulated ``n_records`` times (:func:`~ddfilter_lite.foundations.scenarios.simulate_scenario`);
    the RMS error of every stable pair of the grid is averaged over the records, from the start
    ``x0 = z[0]``, ``dx0 = (z[1] - z[0]) / dt``.

    Returns
    -------
    dict
        ``best`` (problem -> (g, h)), ``own`` (problem -> its least mean RMS error) and ``rms`` ((design, use) ->
        mean RMS error on problem ``use`` of the pair best for problem ``design``).

    Examples
    --------
    >>> import numpy as np
    >>> out = mismatched_gains(np.linspace(0.05, 1.95, 20), np.linspace(0.01, 1.5, 20), 3, np.random.default_rng(0))
    >>> all(out["rms"][(k, k)] == out["own"][k] for k in out["own"])
    True
    >>> bool(out["rms"][("train", "balloon")] > out["own"]["balloon"])
    True
    """
    gs, hs = np.asarray(gs, dtype=float), np.asarray(hs, dtype=float)
    grids, best, own = {}, {}, {}
    for kind, n, dt in scenarios_:
        runs = []
        for _ in range(n_records):
            truth, z = scenarios.simulate_scenario(kind, n, rng, dt=dt)
            runs.append(gh.gh_rmse_grid(z, truth, gs, hs, x0=z[0], dx0=(z[1] - z[0]) / dt, dt=dt))
        grids[kind] = np.mean(runs, axis=0)
        i, j = np.unravel_index(np.argmin(grids[kind]), grids[kind].shape)
        best[kind], own[kind] = (float(gs[i]), float(hs[j])), float(grids[kind][i, j])
    index = {k: np.unravel_index(np.argmin(g), g.shape) for k, g in grids.items()}
    rms = {(d, u): float(grids[u][index[d]]) for d in grids for u in grids}
    return {"best": best, "own": own, "rms": rms}


def transition_form_z(model, xs, ys, u=None):
    """Standardized errors of the sample means against the transition form of the means, Eqs. (3.20)-(3.21).

    The means are written in closed form through the transition matrix (Eq. 3.12, with the input terms the
    thesis drops by setting B = 0): :math:`\\mathbb{E}[x_k] = \\Phi_{k,0}\\bar x_0 + \\sum_{i<k}
    \\Phi_{k,i+1} B_i u_i` and :math:`\\mathbb{E}[y_k] = C_k \\mathbb{E}[x_k] + D_k u_k`, with the time index
    of the state's mean on both sides (the thesis prints :math:`x_{k+1}` on the left of (3.20) and
    :math:`\\Phi_{k-1,0}` in (3.21); the errata row ``3.1.5-transition-indices`` checks the printed indices). The
    standard errors are those of a sample mean, :math:`\\sqrt{\\Sigma_{ii}/n}`, with the propagated covariances
    (valid for any noise shape).

    Parameters
    ----------
    model : LinearStateSpace
    xs, ys : ndarray, shapes (n_runs, N, nx) and (n_runs, N, ny)
    u : array_like, shape (N, nu), optional

    Returns
    -------
    dict
        ``"state means, transition form (3.20)"`` and ``"output means, transition form (3.21)"`` -> arrays of
        standardized errors, roughly standard normal when the formulas hold.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate_many
    >>> m = LinearStateSpace(A=[[0.5]], C=[[2.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[3.0], P0=[[1.0]])
    >>> x, y = simulate_many(m, 5, 4000, np.random.default_rng(0))
    >>> z = transition_form_z(m, x, y)
    >>> list(z), bool(max(np.abs(v).max() for v in z.values()) < 4)
    (['state means, transition form (3.20)', 'output means, transition form (3.21)'], True)
    """
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    n_runs, n = xs.shape[:2]
    u = check_input(u, n, model.nu)
    x0_mean, _ = model.require_initial()
    x_mean = np.empty((n, model.nx))
    y_mean = np.empty((n, model.ny))
    for k in range(n):
        m = transition_matrix(model, k, 0) @ x0_mean
        for i in range(k):
            m = m + transition_matrix(model, k, i + 1) @ model.at(i)[1] @ u[i]
        x_mean[k] = m
        _, _, C, D, *_ = model.at(k)
        y_mean[k] = C @ m + D @ u[k]
    theory = propagate_moments(model, n, u)   # only for the covariances of the standard errors
    return {"state means, transition form (3.20)":
            standardized_error(xs.mean(0), x_mean, mean_standard_error(theory["P"], n_runs)),
            "output means, transition form (3.21)":
            standardized_error(ys.mean(0), y_mean, mean_standard_error(theory["Vy"], n_runs))}


def _given(cov, target, given):
    """Regression weights and conditional covariance of components ``target`` given ``given`` (joint Gaussian)."""
    S_gg = cov[np.ix_(given, given)]
    S_tg = cov[np.ix_(target, given)]
    W = sla.solve(S_gg, S_tg.T, assume_a="pos").T
    return W, cov[np.ix_(target, target)] - W @ S_tg.T


def markov_checks(model, n):
    """Remarks 3.3-3.4 on the joint Gaussian of ``[x_0..x_{N-1}, y_0..y_{N-1}]`` (:func:`stacked_moments`).

    At the last step ``k = N - 1``: the state's conditional distribution given all earlier states puts no weight
    on states before ``k - 1`` and has the covariance it has given ``x_{k-1}`` alone (Markov, Remark 3.3); the
    output's conditional variance given all earlier outputs is smaller than given ``y_{k-1}`` alone (the earlier
    outputs add information: not Markov, Remark 3.4).

    Returns
    -------
    dict
        ``state_old_weight`` (largest absolute weight on ``x_0..x_{k-2}``), ``state_cov_gap`` (largest absolute
        difference of the two conditional covariances of ``x_k``), ``output_var_last`` and ``output_var_all``
        (trace of the conditional covariance of ``y_k`` given ``y_{k-1}`` alone and given ``y_0..y_{k-1}``) and
        ``output_old_weight`` (largest absolute weight on ``y_0..y_{k-2}``).

    Raises
    ------
    ValueError
        When ``n < 3``.

    Examples
    --------
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> m = LinearStateSpace(A=[[0.8]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> out = markov_checks(m, 6)
    >>> out["state_old_weight"] < 1e-12, out["output_var_all"] < out["output_var_last"]
    (True, True)
    """
    if n < 3:
        raise ValueError(f"markov_checks needs n >= 3 steps; got {n}")
    _, cov = stacked_moments(model, n, np.zeros((n, model.nu)))   # the covariances do not depend on u
    nx, ny, k = model.nx, model.ny, n - 1

    def xs(i0, i1):
        return list(range(i0 * nx, i1 * nx))

    def ys(i0, i1):
        return [n * nx + i for i in range(i0 * ny, i1 * ny)]

    W_all, P_all = _given(cov, xs(k, k + 1), xs(0, k))
    _, P_last = _given(cov, xs(k, k + 1), xs(k - 1, k))
    Wy_all, V_all = _given(cov, ys(k, k + 1), ys(0, k))
    _, V_last = _given(cov, ys(k, k + 1), ys(k - 1, k))
    return {"state_old_weight": float(np.max(np.abs(W_all[:, :(k - 1) * nx]))),
            "state_cov_gap": float(np.max(np.abs(P_all - P_last))),
            "output_var_last": float(np.trace(V_last)), "output_var_all": float(np.trace(V_all)),
            "output_old_weight": float(np.max(np.abs(Wy_all[:, :(k - 1) * ny])))}


def hankel_check(A, B, C, n_blocks):
    """Eqs. (4.5)-(4.6): the block Hankel matrix of the Markov parameters and its factorization.

    The Markov parameters :math:`H_k` are read off the simulated impulse response of
    :math:`x_{k+1} = A x_k + B u_k`, :math:`y_k = C x_k` (one input at a time), not from the formula
    :math:`C A^{k-1} B`; the Hankel matrix of ``n_blocks`` x ``n_blocks`` blocks is compared with the product of
    the observability matrix (``n_blocks`` block rows) and the controllability matrix (``n_blocks`` block
    columns).

    Returns
    -------
    dict
        ``hankel`` (the matrix), ``max_abs_diff`` (against the product), ``rank`` (numerical rank, numpy's
        default tolerance), ``n_x``, and ``minimal`` (whether (A, B) is controllable and (A, C) observable).

    Examples
    --------
    A controllable and observable pair of modes gives rank two; dropping the input of one mode leaves one:

    >>> out = hankel_check([[0.5, 0.0], [0.0, -0.3]], [[1.0], [1.0]], [[1.0, 1.0]], 4)
    >>> out["max_abs_diff"] < 1e-12, out["rank"], out["n_x"], out["minimal"]
    (True, 2, 2, True)
    >>> hankel_check([[0.5, 0.0], [0.0, -0.3]], [[1.0], [0.0]], [[1.0, 1.0]], 4)["rank"]
    1
    """
    A, B, C = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C))
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    n_markov = 2 * n_blocks - 1
    H = np.zeros((n_markov, ny, nu))
    for j in range(nu):   # impulse on input j at time 0: x_1 = B e_j, y_k = C x_k
        x = B[:, j].copy()
        for k in range(n_markov):
            H[k, :, j] = C @ x
            x = A @ x
    hankel = np.block([[H[r + c] for c in range(n_blocks)] for r in range(n_blocks)])
    powers = [np.linalg.matrix_power(A, i) for i in range(n_blocks)]
    obs = np.vstack([C @ P for P in powers])
    ctrb = np.hstack([P @ B for P in powers])
    big_o = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(nx)])
    big_c = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(nx)])
    minimal = bool(np.linalg.matrix_rank(big_o) == nx and np.linalg.matrix_rank(big_c) == nx)
    return {"hankel": hankel, "max_abs_diff": float(np.max(np.abs(hankel - obs @ ctrb))),
            "rank": int(np.linalg.matrix_rank(hankel)), "n_x": nx, "minimal": minimal}


def _arma11(a, c, n, n_records, rng, burn_in=500):
    """``n_records`` records of ``y_k = a y_(k-1) + e_k + c e_(k-1)``, unit-variance white ``e``, after a burn-in."""
    from scipy.signal import lfilter

    e = rng.standard_normal((n_records, n + burn_in))
    return lfilter([1.0, c], [1.0, -a], e, axis=1)[:, burn_in:]


def _ar_ls(y, order):
    """Least-squares AR(order) coefficients of each record (rows of ``y``): the prediction-error estimate."""
    out = []
    for rec in y:
        X = np.column_stack([rec[order - j - 1: len(rec) - j - 1] for j in range(order)])
        out.append(np.linalg.lstsq(X, rec[order:], rcond=None)[0])
    return np.array(out)


def pem_convergence(a, c, order, ns, n_records, rng):
    """Eqs. (4.15)-(4.16): a least-squares AR(``order``) fit to an ARMA(1,1) process (outside the AR family) tends
    to :math:`\\theta^*`, the AR model of least expected squared prediction error.

    :math:`\\theta^*` solves the normal equations with the process's true autocovariances
    (:math:`\\gamma_0 = (1 + 2ac + c^2)/(1 - a^2)`, :math:`\\gamma_1 = (1 + ac)(a + c)/(1 - a^2)`,
    :math:`\\gamma_j = a\\gamma_{j-1}`).

    Returns
    -------
    dict
        ``theta_star`` and ``rms`` (root mean square over the records of :math:`|\\hat\\theta_N - \\theta^*|`, one per
        ``N`` of ``ns``).

    Examples
    --------
    >>> import numpy as np
    >>> out = pem_convergence(0.7, 0.5, 2, [200, 3200], 100, np.random.default_rng(0))
    >>> bool(out["rms"][1] < out["rms"][0] / 2)
    True
    """
    g = [(1 + 2 * a * c + c * c) / (1 - a * a), (1 + a * c) * (a + c) / (1 - a * a)]
    while len(g) < order + 1:
        g.append(a * g[-1])
    theta = sla.solve(sla.toeplitz(g[:order]), g[1:order + 1], assume_a="pos")
    rms = []
    for n in ns:
        est = _ar_ls(_arma11(a, c, int(n), n_records, rng), order)
        rms.append(float(np.sqrt(np.mean(np.sum((est - theta) ** 2, axis=1)))))
    return {"theta_star": theta, "rms": rms}


def ar1_efficiency(a, n, n_records, rng):
    """Asymptotic efficiency of the prediction-error estimate: the variance over ``n_records`` records of the
    least-squares estimate of ``a`` in :math:`y_k = a y_{k-1} + e_k` (Gaussian ``e``), against the Cramer-Rao bound
    :math:`(1 - a^2)/N`.

    Returns
    -------
    dict
        ``variance`` (of the estimates), ``crb`` and ``mean`` (of the estimates).

    Examples
    --------
    >>> import numpy as np
    >>> out = ar1_efficiency(0.8, 1000, 2000, np.random.default_rng(0))
    >>> bool(abs(out["variance"] / out["crb"] - 1) < 0.1)
    True
    """
    est = _ar_ls(_arma11(a, 0.0, n, n_records, rng), 1)[:, 0]
    return {"variance": float(np.var(est, ddof=1)), "crb": (1 - a * a) / n, "mean": float(np.mean(est))}


def _fir_moments(model, L, var_e, n_taps):
    """Stationary covariances of the regressor ``[y_k .. y_{k-n+1}]`` and its cross-covariance with
    ``z_k = L x_k + e_k`` (scalar output, scalar z)."""
    st = stationary_initial(model)
    A, C, R, P = st.A, st.C, st.R, st.P0
    L = np.atleast_2d(np.asarray(L, dtype=float))
    ry = [float((C @ np.linalg.matrix_power(A, j) @ P @ C.T)[0, 0]) + (float(R[0, 0]) if j == 0 else 0.0)
          for j in range(n_taps)]
    rzy = np.array([float((L @ np.linalg.matrix_power(A, j) @ P @ C.T)[0, 0]) for j in range(n_taps)])
    return sla.toeplitz(ry), rzy, float((L @ P @ L.T)[0, 0]) + var_e


def _fir_mse(w, Ryy, rzy, var_z):
    return float(var_z - 2 * w @ rzy + w @ Ryy @ w)


def _lags(y, n_taps):
    """Rows ``[y_k, y_{k-1}, .., y_{k-n+1}]`` for ``k = n-1 .. N-1``."""
    return np.column_stack([y[n_taps - 1 - j: len(y) - j] for j in range(n_taps)])


def fir_class_check(model, L, sd_e, n_taps, wrong_model, n_id, n_vl, rng):
    """Section 4.2.5 in a linear example: the class is the filters :math:`\\hat z_k = w^\\top [y_k .. y_{k-n+1}]`.

    Three members of the class are scored by their mean-square error on the true system
    (scalar ``y``, scalar ``z = L x + e`` with ``e`` of standard deviation ``sd_e``, stationary):

    - the class's minimum variance, from the true system's covariances (the Wiener solution in the class);
    - the *direct* filter: least squares of ``z`` on the regressor over ``n_id`` simulated samples, then scored
      exactly (with the true covariances) and on ``n_vl`` fresh simulated samples;
    - the *two-step* filter of the class: the Wiener solution computed from ``wrong_model`` (the identified
      model with its modelling error), scored exactly on the true system.

    Returns
    -------
    dict
        ``mse_min``, ``mse_direct`` (exact), ``mse_direct_vl`` (on the validation samples), ``mse_two_step``
        (exact), and the weights ``w_min``, ``w_direct``, ``w_two_step``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> true = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    >>> wrong = LinearStateSpace(A=[[0.5]], C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    >>> out = fir_class_check(true, [[1.0]], 0.5, 5, wrong, 20000, 20000, np.random.default_rng(0))
    >>> out["mse_min"] <= out["mse_direct"] < out["mse_two_step"]
    True
    """
    Ryy, rzy, var_z = _fir_moments(model, L, sd_e**2, n_taps)
    w_min = sla.solve(Ryy, rzy, assume_a="pos")
    Rw, rw, _ = _fir_moments(wrong_model, L, sd_e**2, n_taps)
    w_two = sla.solve(Rw, rw, assume_a="pos")
    L2 = np.atleast_2d(np.asarray(L, dtype=float))
    st = stationary_initial(model)

    def draw(n):
        tr = simulate(st, n + n_taps - 1, rng)
        z = (tr.x @ L2.T)[:, 0] + sd_e * rng.standard_normal(tr.x.shape[0])
        return _lags(tr.y[:, 0], n_taps), z[n_taps - 1:]

    X_id, z_id = draw(n_id)
    w_dir = np.linalg.lstsq(X_id, z_id, rcond=None)[0]
    X_vl, z_vl = draw(n_vl)
    return {"mse_min": _fir_mse(w_min, Ryy, rzy, var_z), "mse_direct": _fir_mse(w_dir, Ryy, rzy, var_z),
            "mse_direct_vl": float(np.mean((X_vl @ w_dir - z_vl) ** 2)),
            "mse_two_step": _fir_mse(w_two, Ryy, rzy, var_z),
            "w_min": w_min, "w_direct": w_dir, "w_two_step": w_two}

