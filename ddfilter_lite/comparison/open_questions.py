"""The thesis's open questions, as replicas: B estimated, predicted or filtered estimate, a partial desired variable.

**B estimated** (future development 1). Chapter 7 gives the standard solutions the true input
matrix ``B``. :func:`estimate_b_replica` fits, on one identification set, the standard
solutions with ``B`` known (as in the thesis), with ``B`` estimated jointly with ``A`` by IV
(Section 5.1), the subspace solution (N4SID from ``(y, u)``: ``A``, ``B``, ``C`` and the Kalman
gain of the identified innovation form, no ALS; :func:`~ddfilter_lite.standard.subspace.subspace_filter`)
and the direct solution (which never needs ``B``), and scores every one with the NRMSE fit (7.20).

**Predicted or filtered** (Section 6.2 leaves it open; the thesis fits the filtered estimate).
The steady-state Kalman filter gives both :math:`\\hat x_{k|k}` (the reference equation (6.18),
:math:`\\theta_0 = [(I-KC)A,\\ K,\\ (I-KC)B]`, filter-form gain ``K``) and the one-step prediction

.. math::

    \\hat x_{k|k-1} &= A(I - KC)\\,\\hat x_{k-1|k-2}\\\\
    &\\quad {}+ AK\\,y_{k-1} + B\\,u_{k-1},\\\\
    \\theta_0^{pred} &= [A(I-KC),\\ AK,\\ B],

the same structure with ``y`` delayed one sample and the predictor-form gain ``AK``. A
direct fit of either is an OE fit (:func:`~ddfilter_lite.direct.oe.fit_oe`) of ``z`` on
``(y, u)`` or on ``(y delayed, u)``. :func:`filtered_or_predicted_replica` fits both on one
identification set and scores each against its own optimum: the relative parameter error
:math:`\\|\\hat\\theta - \\theta_0\\|_F/\\|\\theta_0\\|_F` and the NRMSE fit (7.20) on the validation set.

**A desired variable that is not the whole state** (future development 2b, :math:`z = c_2x`).
:func:`partial_state_replica` fits the rational direct filter
(:func:`~ddfilter_lite.direct.polynomial.fit_rational_oe`) of orders ``1 .. nx`` to the scalar
``z`` and scores each, with the Baseline :math:`c_2\\hat x_{k|k}`, on the validation set. The
standard solution of the thesis identifies ``A`` by IV from the measured *state*
(Section 5.1), which a scalar ``z`` does not give; the replica therefore also scores the
subspace route (:func:`subspace_filter_scalar`, as :func:`~ddfilter_lite.standard.subspace.subspace_filter`: the model from
``(y, u)`` and the map to ``z`` by regression), which needs no state measurement.
"""

from __future__ import annotations

import numpy as np

from ddfilter_lite.comparison.metrics import filter_fit, nrmse_fit
from ddfilter_lite.direct.oe import fit_oe
from ddfilter_lite.direct.polynomial import fit_rational_oe
from ddfilter_lite.foundations.kalman import SteadyStateFilter, steady_state_kalman
from ddfilter_lite.foundations.models import desired_variable, simulate
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["ESTIMATE_B_SOLUTIONS", "STORED_KINDS", "stored_name", "estimate_b_replica", "predictor_theta", "delayed", "filtered_or_predicted_replica", "partial_state_replica",
           "subspace_filter_scalar"]


#: The solutions of :func:`estimate_b_replica`, in its order.
ESTIMATE_B_SOLUTIONS = ("Baseline", "Standard QR", "Standard QR, B estimated", "Standard QhatRhat, B estimated",
                        "Standard N4SID", "Direct")


#: The kinds of arrays the replicas of this module store (see :func:`stored_name`).
STORED_KINDS = ("fit", "failed", "converged", "constrained", "fit_baseline", "theta_error")


def stored_name(kind, name, order=None):
    """Name of an array the replicas of this module store; the one place that names them.

    ``kind`` is one of :data:`STORED_KINDS`; ``name`` a solution or estimate (``,`` dropped, spaces
    as ``_``, as :func:`~ddfilter_lite.engine.results.array_name` does); ``order``, when given,
    the order of a filter, appended.

    Raises
    ------
    ValueError
        For a ``kind`` not in :data:`STORED_KINDS` or an empty ``name``.

    Examples
    --------
    >>> stored_name("fit", "Standard QR, B estimated"), stored_name("failed", "Direct")
    ('fit_Standard_QR_B_estimated', 'failed_Direct')
    >>> stored_name("fit", "direct", order=3), stored_name("fit_baseline", "predicted")
    ('fit_direct_3', 'fit_baseline_predicted')
    """
    if kind not in STORED_KINDS:
        raise ValueError(f"kind must be one of {STORED_KINDS}; got {kind!r}")
    if not str(name):
        raise ValueError("name must not be empty")
    key = f"{kind}_{str(name).replace(',', '').replace(' ', '_')}"
    return key if order is None else f"{key}_{int(order)}"


def estimate_b_replica(experiment, rng):
    """One replica of the B-estimated comparison: every solution of :data:`ESTIMATE_B_SOLUTIONS`.

    A solution that fails (it raises, or its filter is unstable) gives NaN fits and
    ``failed_<solution> = 1.0`` so that the study counts it; its message is not kept.

    Parameters
    ----------
    experiment : Experiment
        With an input (``nu >= 1``).
    rng : numpy.random.Generator

    Returns
    -------
    dict
        ``fit_<solution>`` (NRMSE (7.20) per state against the true state on the validation
        set, shape (nx,); ``,`` dropped and spaces as ``_``), ``failed_<solution>`` (0.0 or
        1.0), and ``B_iv``, ``B_n4sid`` (the estimated ``B`` in the basis of ``z``; NaN when
        that solution failed before estimating it).

    Raises
    ------
    ValueError
        When the experiment's model has no input.

    Notes
    -----
    The arrays are named by :func:`stored_name`.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment, multisine
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=400, n_vl=400, u=multisine(800, amplitude=1.0))
    >>> out = estimate_b_replica(experiment, np.random.default_rng(0))
    >>> sorted(k for k in out if k.startswith("fit_"))
    ['fit_Baseline', 'fit_Direct', 'fit_Standard_N4SID', 'fit_Standard_QR', 'fit_Standard_QR_B_estimated', 'fit_Standard_QhatRhat_B_estimated']
    >>> out["B_iv"].shape
    (1, 1)
    """
    from ddfilter_lite.standard.solution import standard_solution
    from ddfilter_lite.standard.subspace import subspace_filter

    model = experiment.model
    if not model.nu:
        raise ValueError("the B-estimated comparison needs an experiment with an input")
    data, tr = experiment.identification(rng)
    out = {"B_iv": np.full(model.B.shape, np.nan), "B_n4sid": np.full(model.B.shape, np.nan)}

    shared = {}

    def baseline():
        return _steady(model).filter

    def qr_known():
        return standard_solution(data, Q=model.Q, R=model.R, B=model.B).filter

    def qr_estimated():
        sol = standard_solution(data, Q=model.Q, R=model.R, estimate_B=True)
        out["B_iv"] = sol.B
        shared["system"] = (sol.A, sol.B, sol.C)   # the IV estimates, once for both B-estimated solutions
        return sol.filter

    def qhrh_estimated():
        return standard_solution(data, estimate_B=True, system=shared.get("system")).filter

    def n4sid():
        sf = subspace_filter(data)
        out["B_n4sid"] = sf.B
        return sf.filter

    def direct():
        return fit_oe(data).filter

    makers = dict(zip(ESTIMATE_B_SOLUTIONS, (baseline, qr_known, qr_estimated, qhrh_estimated, n4sid, direct),
                      strict=True))
    for name, make in makers.items():
        key, failed = stored_name("fit", name), stored_name("failed", name)
        try:
            flt = make().require_stable()
            out[key] = filter_fit(flt, tr.y, tr.x, experiment.n_id, tr.u)
            out[failed] = 0.0
        except Exception:      # counted per solution (an UnstableFilterError among them); the replica goes on
            out[key] = np.full(model.nx, np.nan)
            out[failed] = 1.0
    return out


_OPTIMAL = {}


def _steady(model):
    """``steady_state_kalman(model)``, solved once per model (every replica's Baseline is the same filter)."""
    key = tuple((M.shape, M.tobytes()) for M in (model.A, model.B, model.C, model.D, model.G, model.Q, model.R))
    if key not in _OPTIMAL:
        _OPTIMAL.clear()    # one model at a time: the studies run one experiment per call
        _OPTIMAL[key] = steady_state_kalman(model)
    return _OPTIMAL[key]


def delayed(y):
    """``y`` one sample later: row ``k`` is ``y_(k-1)``, row 0 is zero; ``y`` of shape (N, ny), result (N, ny).

    Examples
    --------
    >>> import numpy as np
    >>> print(delayed(np.array([[1.0], [2.0], [3.0]])).ravel())
    [0. 1. 2.]
    """
    y = np.asarray(y, dtype=float)
    return np.vstack([np.zeros((1, y.shape[1])), y[:-1]])


def predictor_theta(model):
    """The optimal one-step predictor of the state as a SteadyStateFilter on ``(y delayed, u)``.

    :math:`\\theta_0^{pred} = [A(I-KC),\\ AK,\\ B]` with the filter-form gain ``K`` of the DARE.

    Parameters
    ----------
    model : LinearStateSpace
        Time invariant.

    Returns
    -------
    SteadyStateFilter
        ``A1 = A(I - KC)``, ``By0 = AK`` (the predictor-form gain), ``Bu1 = B``; applied to
        :func:`delayed` ``y`` it gives :math:`\\hat x_{k|k-1}`.

    Examples
    --------
    The predictor's gain is the predictor-form gain ``A K`` of the DARE; for the scalar random walk
    with unit variances that is :math:`(\\sqrt 5 - 1)/2`:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> pred = predictor_theta(LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> print(np.round(pred.theta, 6), round(float(np.sqrt(5) - 1) / 2, 6))
    [[0.381966 0.618034]] 0.618034
    """
    ss = _steady(model)
    A, C = model.A, model.C
    IKC = np.eye(model.nx) - ss.K @ C
    return SteadyStateFilter(A @ IKC, ss.K_predictor, model.B if model.nu else None)


def _relative_error(theta, theta0):
    return float(np.linalg.norm(theta - theta0) / np.linalg.norm(theta0))


def filtered_or_predicted_replica(experiment, rng):
    """One replica: the direct filter fitted on the filtered and on the predicted estimate.

    Parameters
    ----------
    experiment : Experiment
    rng : numpy.random.Generator

    Returns
    -------
    dict
        ``fit_filtered``, ``fit_predicted`` (per state, shape (nx,), NRMSE on the validation
        set against the true state), ``fit_baseline_filtered``, ``fit_baseline_predicted``
        (the two optima), ``theta_error_filtered``, ``theta_error_predicted`` (floats,
        :math:`\\|\\hat\\theta - \\theta_0\\|_F/\\|\\theta_0\\|_F` against their own optimum).

    Raises
    ------
    UnstableFilterError
        When either direct fit is unstable (and the errors of the fits).

    Examples
    --------
    The filtered estimate (which reads ``y_k``) beats the one-step prediction:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment, multisine
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=400, n_vl=400, u=multisine(800, amplitude=1.0))
    >>> out = filtered_or_predicted_replica(experiment, np.random.default_rng(0))
    >>> bool(out[stored_name("fit", "filtered")][0] > out[stored_name("fit", "predicted")][0]), sorted(out)[:2]
    (True, ['fit_baseline_filtered', 'fit_baseline_predicted'])
    """
    model = experiment.model
    data, tr = experiment.identification(rng)
    u = tr.u if model.nu else None
    filt0 = _steady(model).filter
    pred0 = predictor_theta(model)      # the same DARE solution (solved once)
    y_del = delayed(tr.y)
    filt = fit_oe(data).filter
    pred = fit_oe(IdentificationData(y_del[: experiment.n_id], data.z, data.u if model.nu else None)).filter
    filt.require_stable()
    pred.require_stable()
    out = {}
    for kind, flt, opt, y_in in (("filtered", filt, filt0, tr.y), ("predicted", pred, pred0, y_del)):
        out[stored_name("fit", kind)] = filter_fit(flt, y_in, tr.x, experiment.n_id, u)
        out[stored_name("fit_baseline", kind)] = filter_fit(opt, y_in, tr.x, experiment.n_id, u)
        out[stored_name("theta_error", kind)] = _relative_error(flt.theta, opt.theta)
    return out


def partial_state_replica(experiment, c2, rng, orders=None, sigma_z=None):
    """One replica with the desired variable :math:`z = c_2x` (a scalar) instead of the whole state.

    Parameters
    ----------
    experiment : Experiment
        Its system, sizes and input; ``z`` is measured on the identification set with noise of
        standard deviation ``sigma_z`` (default: that of ``c_2 e`` under the experiment's ``Sigma_e``).
    c2 : array_like, shape (nx,)
    rng : numpy.random.Generator
    orders : sequence of int, optional
        Orders of the rational direct filter (default ``1 .. nx``).
    sigma_z : float, optional
        Standard deviation of the noise of the measured ``z``.

    Returns
    -------
    dict
        Floats, named by :func:`stored_name`: ``fit_baseline``, ``fit_direct_<n>`` for each order,
        ``fit_subspace`` (NRMSE (7.20) against the noise-free :math:`c_2 x` on the validation set),
        ``converged_direct_<n>`` (1.0 or 0.0, the optimizer's own test) and ``constrained_direct_<n>``
        (1.0 when the fit's stability barrier was active, see
        :func:`~ddfilter_lite.direct.polynomial.fit_rational_oe`).

    Raises
    ------
    ValueError
        When ``c2`` does not have ``nx`` entries (and the errors of the fits).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment, multisine
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=400, n_vl=400, u=multisine(800, amplitude=1.0))
    >>> out = partial_state_replica(experiment, [1.0], np.random.default_rng(0), sigma_z=0.5)
    >>> sorted(out)
    ['constrained_direct_1', 'converged_direct_1', 'fit_baseline', 'fit_direct_1', 'fit_subspace']
    """
    model = experiment.model
    c2 = np.asarray(c2, dtype=float).ravel()
    if c2.shape != (model.nx,):
        raise ValueError(f"c2 must have {model.nx} entries (one per state); got shape {c2.shape}")
    orders = tuple(range(1, model.nx + 1)) if orders is None else tuple(int(o) for o in orders)
    if sigma_z is None:
        sigma_z = float(np.sqrt(c2 @ experiment.Sigma_e @ c2))
    tr = simulate(model, experiment.n, rng, u=experiment.u)
    n_id = experiment.n_id
    zt = tr.x @ c2
    z = zt[:n_id] + desired_variable(np.zeros((n_id, 1)), np.array([[sigma_z**2]]), rng)[:, 0]
    u = tr.u if model.nu else None
    vl = slice(n_id, None)
    truth = zt[vl, None]
    base = _steady(model).filter
    out = {stored_name("fit", "baseline"): nrmse_fit(truth, (base.apply(tr.y, u) @ c2)[vl, None])[0]}
    for n in orders:
        fit = fit_rational_oe(tr.y[:n_id], z, u[:n_id] if u is not None else None, order=n)
        out[stored_name("fit", "direct", n)] = nrmse_fit(truth, fit.filter.apply(tr.y, u)[vl])[0]
        out[stored_name("converged", "direct", n)] = float(fit.converged)
        out[stored_name("constrained", "direct", n)] = float(fit.constrained)
    sub = subspace_filter_scalar(tr.y[:n_id], z, u[:n_id] if u is not None else None, model.nx)
    out[stored_name("fit", "subspace")] = nrmse_fit(truth, sub(tr.y, u)[vl])[0]
    return out


def subspace_filter_scalar(y, z, u, nx):
    """The subspace route for a scalar ``z``: N4SID model from ``(y, u)``, then ``z ~ h' xi`` by regression.

    Parameters
    ----------
    y : array_like, shape (N, ny)
    z : array_like, shape (N,)
    u : array_like, shape (N, nu) or None
    nx : int
        Order of the identified model.

    Returns
    -------
    callable
        ``(y, u) -> z_hat`` of shape (N, 1): the identified filter (filter-form gain
        :math:`K_f = A_s^{-1}K_p`) run from rest, mapped by ``h``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> u = np.random.default_rng(1).normal(size=(2000, 1))
    >>> tr = simulate(model, 2000, np.random.default_rng(0), u=u)
    >>> estimate = subspace_filter_scalar(tr.y, tr.x[:, 0], u, 1)
    >>> estimate(tr.y, u).shape
    (2000, 1)
    """
    from ddfilter_lite.standard.subspace import subspace_identification

    flt = subspace_identification(y, u, nx).steady_filter()
    xi = flt.apply(y, u)
    h = np.linalg.lstsq(xi, np.asarray(z, dtype=float).reshape(-1, 1), rcond=None)[0]

    def apply(y_all, u_all):
        return flt.apply(y_all, u_all) @ h

    return apply

