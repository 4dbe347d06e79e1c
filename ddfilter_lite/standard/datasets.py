"""Simulated identification datasets: the model, the desired variable, :math:`D_{ID}` (Sections 5.1, 7.1.2).

Chapters 5, 6 and 7 all start a study the same way: simulate the system (Eq. 3.1), measure
its state with white noise, :math:`z_k = x_k + e_k` with :math:`e_k \\sim N(0, \\Sigma_e)`
(the desired variable, Eq. 5.2c), and keep :math:`(y, z, u)` of the first ``N_ID`` samples
as the identification set. :func:`simulate_identification` does it once for all of them;
the random draws come in a fixed order (the trajectory first, then the noise ``e``), so a
seeded generator gives the same dataset wherever it is built.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ddfilter_lite.foundations.models import Trajectory, check_model, desired_variable, simulate
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["SimulatedIdentification", "simulate_identification"]


class SimulatedIdentification(NamedTuple):
    """An identification set and the trajectory it was measured on (unpacks as ``data, trajectory``).

    Attributes
    ----------
    data : IdentificationData
        ``y``, ``z``, ``u`` on the first ``n_id`` samples.
    trajectory : Trajectory
        The whole simulation, ``n`` samples.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> data, trajectory = simulate_identification(model, 100, 0.5, np.random.default_rng(0), n_id=60)
    >>> data.n, trajectory.x.shape
    (60, (100, 1))
    """

    data: IdentificationData
    trajectory: Trajectory


def simulate_identification(model, n, Sigma_e, rng, u=None, n_id=None):
    """Simulate ``n`` samples of ``model`` and the identification set of its first ``n_id``.

    Parameters
    ----------
    model : LinearStateSpace
        With its initial condition (``x0_mean``, ``P0``).
    n : int
        Samples simulated (``N = N_ID + N_VL`` in Chapter 7).
    Sigma_e : array_like, shape (nx, nx) (or a scalar when ``nx = 1``)
        Covariance of the desired-variable noise ``e`` (Eq. 5.2c).
    rng : numpy.random.Generator
    u : array_like, shape (n, nu), optional
        The input, required when the model has one.
    n_id : int, optional
        Length of the identification set (default ``n``): the desired variable exists only there.

    Returns
    -------
    SimulatedIdentification
        ``data`` (:class:`~ddfilter_lite.standard.identification.IdentificationData` of ``y``, ``z``
        and ``u`` on samples ``0 .. n_id - 1``) and the whole ``trajectory``.

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace.
    ValueError
        Unless ``1 <= n_id <= n``, and as :func:`~ddfilter_lite.foundations.models.simulate`
        and :func:`~ddfilter_lite.foundations.models.desired_variable`.

    Examples
    --------
    The desired variable is the state plus white noise of covariance ``Sigma_e``:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> data, tr = simulate_identification(model, 20000, 0.25, np.random.default_rng(0))
    >>> bool(np.allclose(data.y, tr.y)), round(float(np.std(data.z - tr.x)), 2)
    (True, 0.5)
    """
    check_model(model)
    n = int(n)
    n_id = n if n_id is None else int(n_id)
    if not 1 <= n_id <= n:
        raise ValueError(f"n_id must be in 1..n = {n}; got {n_id}")
    tr = simulate(model, n, rng, u=u)
    z = desired_variable(tr.x[:n_id], np.atleast_2d(np.asarray(Sigma_e, dtype=float)), rng)
    u_id = tr.u[:n_id] if model.nu else None
    return SimulatedIdentification(IdentificationData(tr.y[:n_id], z, u_id), tr)
