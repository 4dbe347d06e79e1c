"""One Monte-Carlo replica of each of Chapter 5's studies: identification of A and C, ALS for Q and R.

Every function here has the signature ``replica(rng, i, **settings) -> dict`` that
:func:`~ddfilter_lite.comparison.montecarlo.run_replicas` runs, once the settings are bound with
:func:`functools.partial` (module-level functions, so the replicas can run in worker processes):

>>> from functools import partial
>>> from ddfilter_lite.comparison.montecarlo import run_replicas
>>> from ddfilter_lite.comparison.paired import columns
>>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
>>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
>>> run = run_replicas(partial(identification_replica, model=model, Sigma_e=0.01, n=500), 4, seed=0, progress=False)
>>> sorted(columns(run.ok))
['A_IV', 'A_LS', 'C_IV', 'C_LS']

Each replica draws one identification set with
:func:`~ddfilter_lite.standard.datasets.simulate_identification` (or, where no desired variable
is needed, one output record with :func:`~ddfilter_lite.foundations.models.simulate`), so a
replica's numbers are those of the package's calls made by hand on the same generator.
"""

from __future__ import annotations

from ddfilter_lite.foundations.models import check_model, simulate
from ddfilter_lite.standard import identification
from ddfilter_lite.standard.covariance import DEFAULT_LAGS, autocovariance_least_squares
from ddfilter_lite.standard.datasets import simulate_identification

__all__ = ["identification_replica", "als_replica", "als_paths_replica", "als_elements_replica",
           "als_lags_replica"]


def _scalar_model(model):
    check_model(model)
    if model.nx != 1 or model.ny != 1:
        raise ValueError(f"model must be univariate (nx = ny = 1); got nx = {model.nx}, ny = {model.ny}")
    return model


def _dataset(model, Sigma_e, n, rng):
    return simulate_identification(model, n, Sigma_e, rng).data


def identification_replica(rng, i, model, Sigma_e, n):
    """LS and IV estimates of A and C on one identification set of a univariate model (Section 5.1).

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused: the generator carries the replica's stream).
    model : LinearStateSpace
        Univariate (``nx = ny = 1``), with its initial condition.
    Sigma_e : float or array_like, shape (1, 1)
        Variance of the desired-variable noise (Eq. 5.2c).
    n : int
        Samples of the identification set.

    Returns
    -------
    dict of float
        ``A_LS`` (5.8), ``A_IV`` (5.11), ``C_LS`` (5.16), ``C_IV`` (5.19).

    Raises
    ------
    TypeError, ValueError
        When ``model`` is not a univariate LinearStateSpace.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
    >>> est = identification_replica(np.random.default_rng(0), 0, model, 0.01, 20_000)
    >>> round(est["A_IV"], 1), round(est["C_IV"], 1), est["A_LS"] < est["A_IV"]
    (0.8, 3.0, True)
    """
    d = _dataset(_scalar_model(model), Sigma_e, n, rng)
    return {"A_LS": float(identification.a_least_squares(d)[0, 0]),
            "A_IV": float(identification.a_instrumental(d)[0, 0]),
            "C_LS": float(identification.c_least_squares(d)[0, 0]),
            "C_IV": float(identification.c_instrumental(d)[0, 0])}


def als_replica(rng, i, model, Sigma_e, n, m=DEFAULT_LAGS):
    """ALS estimates of Q and R on one identification set of a univariate model (Section 5.2.1).

    The predictor uses the IV estimates of A and C of the same set for the constrained (5.44)
    and unconstrained (5.42) estimates, and the true A and C for a second unconstrained one.

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused).
    model : LinearStateSpace
        Univariate, with its initial condition.
    Sigma_e : float or array_like, shape (1, 1)
    n : int
        Samples of the identification set.
    m : int, default 15
        ALS lags ``0..m-1``.

    Returns
    -------
    dict of float
        ``Q_constrained``, ``R_constrained``, ``Q_iv_ls``, ``R_iv_ls`` (A_IV, C_IV in the
        predictor) and ``Q_true_ls``, ``R_true_ls`` (true A, C).

    Raises
    ------
    TypeError, ValueError
        When ``model`` is not a univariate LinearStateSpace.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
    >>> est = als_replica(np.random.default_rng(0), 0, model, 0.01, 20_000)
    >>> round(est["R_true_ls"], 1), est["Q_constrained"] >= 0 and est["R_constrained"] >= 0
    (0.1, True)
    """
    d = _dataset(_scalar_model(model), Sigma_e, n, rng)
    A_iv, C_iv = identification.a_instrumental(d), identification.c_instrumental(d)
    res = autocovariance_least_squares(A_iv, C_iv, d.y, m=m)
    res_true = autocovariance_least_squares(model.A, model.C, d.y, m=m)
    return {"Q_constrained": float(res.Q[0, 0]), "R_constrained": float(res.R[0, 0]),
            "Q_iv_ls": float(res.Q_ls[0, 0]), "R_iv_ls": float(res.R_ls[0, 0]),
            "Q_true_ls": float(res_true.Q_ls[0, 0]), "R_true_ls": float(res_true.R_ls[0, 0])}


def als_paths_replica(rng, i, model, Sigma_e, n, m=DEFAULT_LAGS):
    """The constrained ALS estimate (5.44) by both solving paths, NNLS and the SDP, on one dataset.

    The true A and C are used in the predictor, so that only the solving path differs.

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused).
    model : LinearStateSpace
        Univariate, with its initial condition.
    Sigma_e : float or array_like, shape (1, 1)
    n : int
    m : int, default 15

    Returns
    -------
    dict
        ``gap``: ``|Q_nnls - Q_sdp| + |R_nnls - R_sdp|`` (float); ``active``: whether the
        unconstrained estimate has a negative element, so that the constraint binds (bool).

    Raises
    ------
    TypeError, ValueError
        When ``model`` is not a univariate LinearStateSpace.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
    >>> out = als_paths_replica(np.random.default_rng(0), 0, model, 0.01, 500)
    >>> out["gap"] < 1e-6
    True
    """
    d = _dataset(_scalar_model(model), Sigma_e, n, rng)
    a = autocovariance_least_squares(model.A, model.C, d.y, m=m, method="nnls")
    b = autocovariance_least_squares(model.A, model.C, d.y, m=m, method="sdp")
    return {"gap": float(abs(a.Q[0, 0] - b.Q[0, 0]) + abs(a.R[0, 0] - b.R[0, 0])),
            "active": bool(a.Q_ls[0, 0] < 0 or a.R_ls[0, 0] < 0)}


def _elements(names, Q, R):
    """``{name: value}`` for the unknowns named ``Q[i,j]`` / ``R[i,j]`` (:attr:`ALSResult.names`)."""
    out = {}
    for name in names:
        i, j = (int(k) for k in name[2:-1].split(","))
        out[name] = float((Q if name[0] == "Q" else R)[i, j])
    return out


def als_elements_replica(rng, i, model, n, m=DEFAULT_LAGS, q_structure="full"):
    """ALS with the true A and C on one output record: each unknown, by the rule, unconstrained and by the solver.

    One record of ``n`` outputs of ``model`` (no input, no desired variable) is simulated. Each
    unknown of :func:`~ddfilter_lite.standard.covariance.autocovariance_least_squares` (named as
    in :attr:`ALSResult.names`, e.g. ``"Q[0,0]"``) is returned three ways: the constrained
    estimate with the package's selection rule (``selection="min-norm"``), the unconstrained
    minimum-norm solution (5.42) and the constrained estimate the solver picks when no rule is
    asked for (``selection="solver"``). Where the design has full rank the first and the last
    coincide.

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused).
    model : LinearStateSpace
        Any size, stationary or with its initial condition.
    n : int
        Outputs simulated.
    m : int, default 15
    q_structure : str, default "full"
        As in :func:`~ddfilter_lite.standard.covariance.autocovariance_least_squares`.

    Returns
    -------
    dict
        ``name`` (constrained, the rule), ``name + " ls"`` (unconstrained) and
        ``name + " solver"`` (constrained, the solver's point) for every unknown (float), and
        ``rank`` (int) of the ALS design.

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
    >>> out = als_elements_replica(np.random.default_rng(0), 0, model, 2000)
    >>> sorted(out)
    ['Q[0,0]', 'Q[0,0] ls', 'Q[0,0] solver', 'R[0,0]', 'R[0,0] ls', 'R[0,0] solver', 'rank']
    >>> out["rank"], out["R[0,0]"] == out["R[0,0] solver"]
    (2, True)
    """
    check_model(model)
    y = simulate(model, n, rng).y
    res = autocovariance_least_squares(model.A, model.C, y, m=m, q_structure=q_structure)
    # the rule acts only on a rank-deficient design; with full rank the solver's answer is the same solve
    pick = res if res.selection == "unique" else autocovariance_least_squares(
        model.A, model.C, y, m=m, q_structure=q_structure, selection="solver")
    out = _elements(res.names, res.Q, res.R)
    out.update({f"{k} ls": v for k, v in _elements(res.names, res.Q_ls, res.R_ls).items()})
    out.update({f"{k} solver": v for k, v in _elements(res.names, pick.Q, pick.R).items()})
    out["rank"] = int(res.rank)
    return out


def als_lags_replica(rng, i, model, Sigma_e, n, m):
    """The unconstrained ALS estimates (5.42) with the true A and C and ``m`` lags, on one dataset.

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused).
    model : LinearStateSpace
        Univariate, with its initial condition.
    Sigma_e : float or array_like, shape (1, 1)
    n : int
    m : int
        ALS lags ``0..m-1``.

    Returns
    -------
    dict
        ``Q_ls``, ``R_ls`` (float) and ``rank`` (int) of the design (2 unknowns).

    Raises
    ------
    TypeError, ValueError
        When ``model`` is not a univariate LinearStateSpace.

    Examples
    --------
    With one lag the design has one row for two unknowns:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
    >>> als_lags_replica(np.random.default_rng(0), 0, model, 0.01, 500, 1)["rank"]
    1
    """
    d = _dataset(_scalar_model(model), Sigma_e, n, rng)
    res = autocovariance_least_squares(model.A, model.C, d.y, m=m)
    return {"Q_ls": float(res.Q_ls[0, 0]), "R_ls": float(res.R_ls[0, 0]), "rank": int(res.rank)}
