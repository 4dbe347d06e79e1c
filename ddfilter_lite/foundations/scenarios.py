"""The three tracking problems of thesis Section 2.2, simulated.

The thesis argues qualitatively how much a g-h filter should trust its prediction for a
train (a lot), a thrown ball (about as much as the camera) and a balloon in a hurricane
(hardly at all). These simulators make the argument testable: each returns the true
position and noisy readings, and :func:`ddfilter_lite.foundations.gh.gh_rmse_grid` finds the gains
that track it best.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SCENARIOS", "simulate_scenario"]

#: name -> what the simulation represents
SCENARIOS = {
    "train": "slow, heavy: velocity changes little between readings; noisy position fixes",
    "ball": "parabola with air drag, tracked by a modest camera",
    "balloon": "a helium balloon in a hurricane: velocity changes wildly between readings",
}


def simulate_scenario(kind, n, rng, dt=1.0):
    """True positions and readings for one scenario of Section 2.2.

    Parameters
    ----------
    kind : {"train", "ball", "balloon"}
    n : int
        Number of readings, at least 2.
    rng : numpy.random.Generator
    dt : float, default 1.0

    Returns
    -------
    truth, z : ndarray, shape (n,)
        True positions and noisy readings.

    Raises
    ------
    ValueError
        For ``n < 2``, a non-positive ``dt`` or an unknown ``kind``.

    Examples
    --------
    The train is read with noise of standard deviation 10:

    >>> import numpy as np
    >>> truth, z = simulate_scenario("train", 2000, np.random.default_rng(0))
    >>> truth.shape, z.shape, round(float(np.std(z - truth)), 0)
    ((2000,), (2000,), 10.0)
    """
    n = int(n)
    if n < 2:
        raise ValueError(f"n must be at least 2; got {n}")
    if not dt > 0:
        raise ValueError(f"dt must be positive; got {dt}")
    if kind == "train":
        accel = rng.normal(0.0, 0.01, n)  # velocity nearly constant
        vel = 10.0 + np.cumsum(accel) * dt
        truth = np.cumsum(vel) * dt
        z = truth + rng.normal(0.0, 10.0, n)
    elif kind == "ball":
        vy, g, drag = 25.0, 9.81, 0.05  # launch speed (m/s), gravity, drag per metre
        x = np.empty(n)
        step = dt / 20
        pos, vel = 0.0, vy
        for k in range(n):  # vertical motion with quadratic drag, sub-stepped
            for _ in range(20):
                vel -= (g + drag * vel * abs(vel)) * step
                pos += vel * step
            x[k] = pos
        truth = x
        z = truth + rng.normal(0.0, 1.5, n)
    elif kind == "balloon":
        vel = np.cumsum(rng.normal(0.0, 3.0, n))  # velocity is a fast random walk
        truth = np.cumsum(vel) * dt
        z = truth + rng.normal(0.0, 1.0, n)
    else:
        raise ValueError(f"kind must be one of {sorted(SCENARIOS)}; got {kind!r}")
    return truth, z
