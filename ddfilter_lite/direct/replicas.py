"""One Monte-Carlo replica of each of Chapter 6's studies: the OE and ARX fits and the stability barrier.

Every function has the signature ``replica(rng, i, **settings) -> dict`` that
:func:`~ddfilter_lite.comparison.montecarlo.run_replicas` runs once the settings are bound with
:func:`functools.partial` (module-level functions, so that worker processes can run them):

>>> from functools import partial
>>> from ddfilter_lite.comparison.montecarlo import run_replicas
>>> from ddfilter_lite.comparison.paired import columns
>>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
>>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
>>> run = run_replicas(partial(oe_arx_replica, model=model, Sigma_e=0.01, n=300), 3, seed=0, progress=False)
>>> sorted(columns(run.ok))
['A1_ARX', 'A1_OE', 'By0_ARX', 'By0_OE', 'nfev']

Each replica draws one identification set with
:func:`~ddfilter_lite.standard.datasets.simulate_identification` and fits it with
:func:`~ddfilter_lite.direct.oe.fit_oe` / :func:`~ddfilter_lite.direct.arx.fit_arx`.
"""

from __future__ import annotations

import numpy as np

from ddfilter_lite.direct.arx import fit_arx
from ddfilter_lite.direct.oe import fit_oe
from ddfilter_lite.foundations.models import check_model
from ddfilter_lite.standard.datasets import simulate_identification

__all__ = ["oe_arx_replica", "oe_replica", "barrier_replica"]


def oe_arx_replica(rng, i, model, Sigma_e, n):
    """OE and ARX fits of the univariate direct filter on one identification set, by parameter name.

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused: the generator carries the replica's stream).
    model : LinearStateSpace
        Univariate (``nx = ny = 1``) without input, with its initial condition.
    Sigma_e : float or array_like, shape (1, 1)
        Variance of the desired-variable noise (Eq. 5.2c).
    n : int
        Samples of the identification set.

    Returns
    -------
    dict
        ``A1_OE``, ``By0_OE``, ``A1_ARX``, ``By0_ARX``: the fitted :math:`A^{[1]}` and
        :math:`B_y^{[0]}` of each structure (float), and ``nfev``, the OE fit's iterations (int).

    Raises
    ------
    TypeError, ValueError
        When ``model`` is not a univariate LinearStateSpace without input.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.8]], C=[[3.0]], Q=[[0.01]], R=[[0.1]]))
    >>> fits = oe_arx_replica(np.random.default_rng(0), 0, model, 0.01, 2000)
    >>> sorted(fits), fits["A1_ARX"] < fits["A1_OE"]
    (['A1_ARX', 'A1_OE', 'By0_ARX', 'By0_OE', 'nfev'], True)
    """
    model = check_model(model)
    if model.nx != 1 or model.ny != 1 or model.nu:
        raise ValueError(f"model must be univariate without input; got nx = {model.nx}, ny = {model.ny}, "
                         f"nu = {model.nu}")
    d = simulate_identification(model, n, Sigma_e, rng).data
    oe_fit, arx_fit = fit_oe(d), fit_arx(d)
    return {"A1_OE": float(oe_fit.theta[0, 0]), "By0_OE": float(oe_fit.theta[0, 1]),
            "A1_ARX": float(arx_fit.theta[0, 0]), "By0_ARX": float(arx_fit.theta[0, 1]),
            "nfev": int(oe_fit.n_iterations)}


def oe_replica(rng, i, model, Sigma_e, n):
    """OE fit on one identification set of ``n`` samples, with a white N(0, 1) input when the model has one.

    The input is drawn first, then the identification set, from the same generator.

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused).
    model : LinearStateSpace
        With its initial condition.
    Sigma_e : array_like, shape (nx, nx)
    n : int

    Returns
    -------
    dict
        ``theta``, the fitted :math:`[A^{[1]} \\mid B_y^{[0]} \\mid B_u^{[1]}]` (ndarray), and ``nfev``
        (int), the fit's iterations.

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import random_model
    >>> model = random_model(2, 1, 1, np.random.default_rng(1), spectral_radius=0.8)
    >>> model = model.with_initial(np.zeros(2), np.eye(2))
    >>> oe_replica(np.random.default_rng(0), 0, model, 0.02 * np.eye(2), 400)["theta"].shape
    (2, 4)
    """
    model = check_model(model)
    u = rng.normal(size=(n, model.nu)) if model.nu else None
    f = fit_oe(simulate_identification(model, n, Sigma_e, rng, u=u).data)
    return {"theta": f.theta, "nfev": int(f.n_iterations)}


def barrier_replica(rng, i, model, Sigma_e, u):
    """OE with and without the stability barrier on one identification set driven by the input ``u``.

    Parameters
    ----------
    rng : numpy.random.Generator
    i : int
        Replica index (unused).
    model : LinearStateSpace
        With an input and its initial condition.
    Sigma_e : array_like, shape (nx, nx)
    u : array_like, shape (n, nu)
        The input of the identification set (its length is the set's).

    Returns
    -------
    dict
        ``rho_free`` and ``rho_kept`` (float): the spectral radius of the fitted :math:`A^{[1]}`
        without (``stable=False``) and with the barrier; ``barrier`` (bool): whether the barrier
        was active in the kept fit; ``nfev`` and ``nfev_free`` (int): the kept and the free fit's
        iterations (:attr:`~ddfilter_lite.direct.structure.DirectFit.n_iterations`);
        ``converged`` and ``converged_free`` (bool): whether each passed the optimality test.
        Neither fit raises when it does not converge (``raise_on_failure=False``).

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import random_model
    >>> model = random_model(2, 1, 1, np.random.default_rng(1), spectral_radius=0.8)
    >>> model = model.with_initial(np.zeros(2), np.eye(2))
    >>> u = np.random.default_rng(2).normal(size=(300, 1))
    >>> out = barrier_replica(np.random.default_rng(0), 0, model, 0.02 * np.eye(2), u)
    >>> sorted(out), out["rho_kept"] < 1
    (['barrier', 'converged', 'converged_free', 'nfev', 'nfev_free', 'rho_free', 'rho_kept'], True)
    """
    model = check_model(model)
    u = np.asarray(u, dtype=float)
    d = simulate_identification(model, u.shape[0], Sigma_e, rng, u=u).data
    free = fit_oe(d, stable=False, raise_on_failure=False)
    kept = fit_oe(d, raise_on_failure=False)
    return {"rho_free": float(free.filter.spectral_radius()), "rho_kept": float(kept.filter.spectral_radius()),
            "barrier": bool(kept.constrained), "nfev": int(kept.n_iterations), "nfev_free": int(free.n_iterations),
            "converged": bool(kept.converged), "converged_free": bool(free.converged)}
