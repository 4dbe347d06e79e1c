"""Linear Gaussian state-space models of thesis Chapter 3: definition, validation, simulation.

The model is Eq. (3.1) with the noise assumptions 3.1-3.5 (Eq. 3.11):

.. math::

    x_{k+1} &= A_k x_k + B_k u_k + G_k w_k,\\\\
    w_k &\\sim N(0, Q_k),\\\\
    y_k &= C_k x_k + D_k u_k + v_k,\\\\
    v_k &\\sim N(0, R_k),\\\\
    x_0 &\\sim N(\\bar x_0, P_0),

with ``w``, ``v`` and ``x_0`` mutually independent and white.

Time convention
---------------
Arrays are time first and indexed from the first measurement: row ``k`` of ``x``, ``y``
and ``u`` holds :math:`x_k`, :math:`y_k`, :math:`u_k` for ``k = 0 .. N-1``. The thesis starts
its measurements at ``k = 1`` after an unmeasured initial state; shifting its time origin
by one (as Section 3.1.1 allows) makes :math:`(\\bar x_0, P_0)` here the statistics of the
state at the first measurement, i.e. the thesis's :math:`x_{1|0}`, :math:`P_{1|0}`.

Time-varying matrices are given as arrays with a leading time axis of length ``N``
(``A`` of shape ``(N, nx, nx)``); the time-invariant case is a plain 2-D array.
``G = None`` means the process noise enters every state directly (``G = I``, the thesis's
assumption from Chapter 5 on); ``B``/``D = None`` means no input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.foundations.recursion import state_recursion

__all__ = [
    "LinearStateSpace",
    "Trajectory",
    "simulate",
    "simulate_many",
    "propagate_moments",
    "check_covariance",
    "check_input",
    "check_model",
    "random_model",
    "desired_variable",
    "stationary_initial",
]


def check_model(model, name="model"):
    """``model`` unchanged if it is a :class:`LinearStateSpace`, else ``TypeError`` naming ``name``.

    Examples
    --------
    >>> check_model({}, "plant")
    Traceback (most recent call last):
    ...
    TypeError: plant must be a LinearStateSpace; got dict
    """
    if not isinstance(model, LinearStateSpace):
        raise TypeError(f"{name} must be a LinearStateSpace; got {type(model).__name__}")
    return model


def check_covariance(M, name, *, definite=False, rtol=1e-10):
    """Validate a covariance matrix: finite, square, symmetric, positive (semi)definite.

    Parameters
    ----------
    M : array_like, shape (n, n)
    name : str
        Named in the error message.
    definite : bool, default False
        Require positive definiteness instead of semidefiniteness.
    rtol : float, default 1e-10
        Relative tolerance of the symmetry and eigenvalue checks.

    Returns
    -------
    ndarray, shape (n, n)
        The symmetrized matrix.

    Raises
    ------
    ValueError
        Naming ``name`` and the property that failed.

    Examples
    --------
    >>> check_covariance([[1.0, 0.5], [0.5, 1.0]], "S")
    array([[1. , 0.5],
           [0.5, 1. ]])
    >>> check_covariance([[1.0, 2.0], [2.0, 1.0]], "S")
    Traceback (most recent call last):
        ...
    ValueError: S ...
    """
    return _checks.covariance(M, name, definite=definite, rtol=rtol)


def _matrix(value, name, rows, cols, n_steps):
    """A 2-D (time-invariant) or 3-D (time-varying) matrix of the given shape."""
    arr = np.asarray(value, dtype=float)
    expect = f"({rows}, {cols})" + (f" or ({n_steps}, {rows}, {cols})" if n_steps else " or (N, rows, cols)")
    if arr.ndim == 2:
        if arr.shape != (rows, cols):
            raise ValueError(f"{name} must have shape {expect}; got {arr.shape}")
    elif arr.ndim == 3:
        if arr.shape[1:] != (rows, cols) or (n_steps is not None and arr.shape[0] != n_steps):
            raise ValueError(f"{name} must have shape {expect}; got {arr.shape}")
    else:
        raise ValueError(f"{name} must have shape {expect}; got {arr.shape}")
    return _checks.finite(arr, name)


@dataclass(frozen=True, init=False, eq=False)
class LinearStateSpace:
    """The linear Gaussian state-space model of Eq. (3.1), validated.

    Parameters
    ----------
    A : array_like, shape (nx, nx) or (N, nx, nx)
    C : array_like, shape (ny, nx) or (N, ny, nx)
    Q : array_like, shape (nw, nw) or (N, nw, nw)
        Process noise covariance, symmetric positive semidefinite.
    R : array_like, shape (ny, ny) or (N, ny, ny)
        Measurement noise covariance, symmetric positive semidefinite.
    B : array_like, shape (nx, nu) or (N, nx, nu), optional
    D : array_like, shape (ny, nu) or (N, ny, nu), optional
    G : array_like, shape (nx, nw) or (N, nx, nw), optional
        ``None`` means ``G = I`` (``nw = nx``).
    x0_mean : array_like, shape (nx,), optional
        Mean of the state at the first measurement (see the module's time convention).
    P0 : array_like, shape (nx, nx), optional
        Its covariance, symmetric positive semidefinite.

    Raises
    ------
    ValueError
        Naming the matrix and the shape expected, or the property (symmetry,
        semidefiniteness, finiteness) that failed.

    Examples
    --------
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[0.5]], x0_mean=[0.0], P0=[[1.0]])
    >>> model.nx, model.ny, model.nu, model.nw, model.time_invariant
    (1, 1, 0, 1, True)
    >>> LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[-1.0]], R=[[0.5]])
    Traceback (most recent call last):
        ...
    ValueError: Q ...
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    G: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    x0_mean: np.ndarray | None
    P0: np.ndarray | None

    def __init__(self, A, C, Q, R, B=None, D=None, G=None, x0_mean=None, P0=None):
        for name, value in (("A", A), ("C", C), ("Q", Q), ("R", R), ("B", B), ("D", D), ("G", G),
                            ("x0_mean", x0_mean), ("P0", P0)):
            if value is not None:
                _checks.real_array(value, name)   # float() would drop an imaginary part silently
        A_ = np.asarray(A, dtype=float)
        if A_.ndim not in (2, 3) or A_.shape[-1] != A_.shape[-2]:
            raise ValueError(f"A must be square, shape (nx, nx) or (N, nx, nx); got {A_.shape}")
        steps = {np.asarray(m).shape[0] for m in (A, B, C, D, G, Q, R) if m is not None and np.ndim(m) == 3}
        if len(steps) > 1:
            raise ValueError(f"time-varying matrices must share one length N; got lengths {sorted(steps)}")
        n_steps = steps.pop() if steps else None
        nx = A_.shape[-1]
        C_ = np.asarray(C, dtype=float)
        if C_.ndim not in (2, 3):
            raise ValueError(f"C must have shape (ny, {nx}) or (N, ny, {nx}); got {C_.shape}")
        ny = C_.shape[-2]
        nu = np.asarray(B).shape[-1] if B is not None else (np.asarray(D).shape[-1] if D is not None else 0)
        G_ = np.eye(nx) if G is None else G
        nw = np.asarray(G_).shape[-1]
        A_ = _matrix(A, "A", nx, nx, n_steps)
        C_ = _matrix(C, "C", ny, nx, n_steps)
        B_ = np.zeros((nx, nu)) if B is None else _matrix(B, "B", nx, nu, n_steps)
        D_ = np.zeros((ny, nu)) if D is None else _matrix(D, "D", ny, nu, n_steps)
        G_ = _matrix(G_, "G", nx, nw, n_steps)
        Q_ = _matrix(Q, "Q", nw, nw, n_steps)
        R_ = _matrix(R, "R", ny, ny, n_steps)
        Q_ = np.array([check_covariance(q, f"Q[{k}]") for k, q in enumerate(Q_)]) if Q_.ndim == 3 else check_covariance(Q_, "Q")
        R_ = np.array([check_covariance(r, f"R[{k}]") for k, r in enumerate(R_)]) if R_.ndim == 3 else check_covariance(R_, "R")
        if x0_mean is not None:
            x0_mean = np.asarray(x0_mean, dtype=float)
            if x0_mean.shape != (nx,):
                raise ValueError(f"x0_mean must have shape ({nx},); got {x0_mean.shape}")
            _checks.finite(x0_mean, "x0_mean")
        if P0 is not None:
            if np.shape(P0) != (nx, nx):
                raise ValueError(f"P0 must have shape ({nx}, {nx}); got {np.shape(P0)}")
            P0 = check_covariance(P0, "P0")
        for name, value in (("A", A_), ("B", B_), ("C", C_), ("D", D_), ("G", G_), ("Q", Q_), ("R", R_),
                            ("x0_mean", x0_mean), ("P0", P0)):
            if value is not None:   # a read-only copy: the validated model cannot be changed behind its checks
                value = np.array(value, dtype=float)
                value.flags.writeable = False
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_n_steps", n_steps)

    # -- sizes -------------------------------------------------------------------
    @property
    def nx(self):
        """Number of states."""
        return self.A.shape[-1]

    @property
    def ny(self):
        """Number of outputs."""
        return self.C.shape[-2]

    @property
    def nu(self):
        """Number of inputs (0 without ``B`` and ``D``)."""
        return self.B.shape[-1]

    @property
    def nw(self):
        """Size of the process noise ``w`` (columns of ``G``)."""
        return self.G.shape[-1]

    @property
    def n_steps(self):
        """Length of the time-varying matrices, ``None`` when time invariant."""
        return self._n_steps

    @property
    def time_invariant(self):
        """Whether every matrix is constant (given as a 2-D array)."""
        return self._n_steps is None

    def at(self, k):
        """The matrices ``(A, B, C, D, G, Q, R)`` in force at step ``k``, as a tuple of 2-D arrays.

        Raises
        ------
        IndexError
            When ``k`` lies outside the horizon of time-varying matrices.
        """
        if self._n_steps is not None and not 0 <= k < self._n_steps:
            raise IndexError(f"step {k} is outside the model's time-varying horizon 0..{self._n_steps - 1}")
        return tuple(m[k] if m.ndim == 3 else m for m in (self.A, self.B, self.C, self.D, self.G, self.Q, self.R))

    def with_initial(self, x0_mean, P0):
        """A copy (a new LinearStateSpace) with another initial condition ``x0_mean``, ``P0``."""
        return LinearStateSpace(self.A, self.C, self.Q, self.R, self.B, self.D, self.G, x0_mean, P0)

    def require_initial(self):
        """The initial condition ``(x0_mean, P0)``; ``ValueError`` when the model has none."""
        if self.x0_mean is None or self.P0 is None:
            raise ValueError("this needs the initial condition: build the model with x0_mean and P0 (Eq. 3.7)")
        return self.x0_mean, self.P0


@dataclass(frozen=True)
class Trajectory:
    """One simulated trajectory, time first.

    Attributes
    ----------
    x : ndarray, shape (N, nx)
    y : ndarray, shape (N, ny)
    u : ndarray, shape (N, nu)
    w : ndarray, shape (N, nw)
        Process noise; row ``k`` drives :math:`x_{k+1}` (the last row is drawn but not used).
    v : ndarray, shape (N, ny)
        Measurement noise.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[0.5]], x0_mean=[0.0], P0=[[1.0]])
    >>> tr = simulate(model, 5, np.random.default_rng(0))
    >>> tr.x.shape, tr.y.shape, tr.u.shape
    ((5, 1), (5, 1), (5, 0))
    >>> bool(np.allclose(tr.y, tr.x + tr.v))
    True
    """

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    w: np.ndarray
    v: np.ndarray


def _check_steps(model, n):
    n = int(n)
    if n < 1:
        raise ValueError(f"the number of steps N must be at least 1; got {n}")
    if model.n_steps is not None and n > model.n_steps:
        raise ValueError(f"N = {n} exceeds the horizon of the time-varying matrices ({model.n_steps})")
    return n


def check_input(u, n, nu, owner="the model"):
    """Validate an input sequence: shape ``(n, nu)``, finite; ``None`` is allowed only when ``nu == 0``.

    Returns
    -------
    ndarray, shape (n, nu)
        The input as floats (``np.zeros((n, 0))`` when ``nu == 0``).

    Raises
    ------
    ValueError
        For a missing, unexpected, wrongly shaped or non-finite ``u``, naming ``owner``.

    Examples
    --------
    >>> check_input(None, 3, 0).shape
    (3, 0)
    >>> check_input(None, 3, 1)
    Traceback (most recent call last):
        ...
    ValueError: the model has 1 input(s): pass u of shape (3, 1)
    """
    if nu == 0:
        if u is not None and np.size(u):
            raise ValueError(f"u was given but {owner} has no input")
        return np.zeros((n, 0))
    if u is None:
        raise ValueError(f"{owner} has {nu} input(s): pass u of shape ({n}, {nu})")
    u = np.asarray(_checks.real_array(u, "u"), dtype=float)
    if u.shape != (n, nu):
        raise ValueError(f"u must have shape ({n}, {nu}) (time first); got {u.shape}")
    return _checks.finite(u, "u")


def _noise(cov, size, rng):
    """Zero-mean Gaussian draws with covariance ``cov`` (semidefinite allowed)."""
    n = cov.shape[-1]
    if cov.shape == (1, 1):  # the univariate models: the root is the square root (LAPACK's V is [[1.0]])
        root = np.sqrt(np.clip(cov, 0.0, None))
    else:
        lam, V = np.linalg.eigh(cov)
        root = V * np.sqrt(np.clip(lam, 0.0, None))
    return rng.standard_normal(size + (n,)) @ root.T


def simulate(model, n, rng, u=None):
    """Simulate Eq. (3.1) for ``n`` steps from a draw of the initial state.

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0`` set.
    n : int
        Number of samples ``N``.
    rng : numpy.random.Generator
    u : array_like, shape (N, nu), optional
        Required when the model has inputs.

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError
        For ``n < 1``, ``n`` beyond the time-varying horizon, a bad ``u``, or a model
        without initial condition.

    Examples
    --------
    The simulated trajectory satisfies the model equations exactly:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.9]], C=[[2.0]], Q=[[1.0]], R=[[0.5]], x0_mean=[0.0], P0=[[1.0]])
    >>> tr = simulate(model, 50, np.random.default_rng(0))
    >>> bool(np.allclose(tr.x[1:], 0.9 * tr.x[:-1] + tr.w[:-1]))
    True
    >>> bool(np.allclose(tr.y, 2.0 * tr.x + tr.v))
    True
    """
    n = _check_steps(model, n)
    u = check_input(u, n, model.nu)
    x0_mean, P0 = model.require_initial()
    x0 = x0_mean + _noise(P0, (), rng)
    if model.time_invariant:
        A, B, C, D, G, Q, R = model.at(0)
        w = _noise(Q, (n,), rng)
        v = _noise(R, (n,), rng)
        drive = np.zeros((n, model.nx))
        drive[0] = x0
        drive[1:] = u[:-1] @ B.T + w[:-1] @ G.T  # x_{k+1} = A x_k + B u_k + G w_k
        x = state_recursion(A, drive)
    else:
        w = np.empty((n, model.nw))
        v = np.empty((n, model.ny))
        x = np.empty((n, model.nx))
        xk = x0
        for k in range(n):
            A, B, C, D, G, Q, R = model.at(k)
            x[k] = xk
            w[k] = _noise(Q, (), rng)
            v[k] = _noise(R, (), rng)
            xk = A @ xk + B @ u[k] + G @ w[k]
    if model.time_invariant:
        y = x @ C.T + u @ D.T + v  # y_k = C x_k + D u_k + v_k
    else:
        y = np.array([model.at(k)[2] @ x[k] + model.at(k)[3] @ u[k] + v[k] for k in range(n)])
    return Trajectory(x=x, y=y, u=u, w=w, v=v)


def simulate_many(model, n, n_runs, rng, u=None):
    """Simulate ``n_runs`` independent trajectories at once (vectorized over runs).

    The draws differ from those of :func:`simulate` with the same generator.

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``.
    n : int
        Samples ``N`` per run.
    n_runs : int
        At least 1.
    rng : numpy.random.Generator
    u : array_like, shape (N, nu), optional
        The same input for every run.

    Returns
    -------
    x : ndarray, shape (n_runs, N, nx)
    y : ndarray, shape (n_runs, N, ny)

    Examples
    --------
    Started from the stationary variance :math:`1/(1 - 0.9^2)`, every sample keeps it:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[0.5]], x0_mean=[0.0], P0=[[1 / 0.19]])
    >>> x, y = simulate_many(model, 3, 20000, np.random.default_rng(0))
    >>> x.shape, y.shape
    ((20000, 3, 1), (20000, 3, 1))
    >>> var = x[:, :, 0].var(axis=0)  # standard error about 5.26 * (2 / 20000) ** 0.5 = 0.05
    >>> print(np.round(var, 2), round(1 / 0.19, 2), bool(np.all(np.abs(var - 1 / 0.19) < 0.2)))
    [5.22 5.22 5.22] 5.26 True
    """
    n = _check_steps(model, n)
    u = check_input(u, n, model.nu)
    n_runs = int(n_runs)
    if n_runs < 1:
        raise ValueError(f"n_runs must be at least 1; got {n_runs}")
    x0_mean, P0 = model.require_initial()
    x = np.empty((n_runs, n, model.nx))
    y = np.empty((n_runs, n, model.ny))
    xk = x0_mean + _noise(P0, (n_runs,), rng)
    for k in range(n):
        A, B, C, D, G, Q, R = model.at(k)
        x[:, k] = xk
        y[:, k] = xk @ C.T + u[k] @ D.T + _noise(R, (n_runs,), rng)
        xk = xk @ A.T + u[k] @ B.T + _noise(Q, (n_runs,), rng) @ G.T
    return x, y


def propagate_moments(model, n, u=None):
    """Means and covariances of the state and output, Eqs. (3.15)-(3.19), with the input terms added.

    .. math::

        \\bar x_{k+1} &= A_k \\bar x_k + B_k u_k,\\\\
        P_{k+1} &= A_k P_k A_k^\\top + G_k Q_k G_k^\\top,\\\\
        \\bar y_k &= C_k \\bar x_k + D_k u_k,\\\\
        \\mathbb{V}[y_k] &= C_k P_k C_k^\\top + R_k.

    Returns
    -------
    dict of ndarrays
        ``x_mean`` (N, nx), ``P`` (N, nx, nx), ``y_mean`` (N, ny), ``Vy`` (N, ny, ny).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.5]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[4.0], P0=[[0.0]])
    >>> m = propagate_moments(model, 3)
    >>> print(m["x_mean"].ravel(), m["P"].ravel(), m["Vy"].ravel())
    [4. 2. 1.] [0.   1.   1.25] [1.   2.   2.25]
    """
    n = _check_steps(model, n)
    u = check_input(u, n, model.nu)
    xm, P = model.require_initial()
    out = {"x_mean": np.empty((n, model.nx)), "P": np.empty((n, model.nx, model.nx)),
           "y_mean": np.empty((n, model.ny)), "Vy": np.empty((n, model.ny, model.ny))}
    for k in range(n):
        A, B, C, D, G, Q, R = model.at(k)
        out["x_mean"][k], out["P"][k] = xm, P
        out["y_mean"][k] = C @ xm + D @ u[k]  # (3.16c)
        out["Vy"][k] = C @ P @ C.T + R  # (3.19d)
        xm = A @ xm + B @ u[k]  # (3.15c)
        P = A @ P @ A.T + G @ Q @ G.T  # (3.18d)
    return out


def random_model(nx, ny, nu, rng, spectral_radius=0.9, noise_scale=0.1):
    """A random stable test system (for examples and tests), observable with probability one.

    ``A`` has the given spectral radius; ``Q = L L^T * noise_scale`` with ``L`` Gaussian (full
    rank with probability one), ``R`` diagonal in ``[0.1, 1]``; ``B`` Gaussian when ``nu > 0``;
    ``x0_mean`` standard normal, ``P0 = I``; ``G = I``. Observability is not checked.

    Parameters
    ----------
    nx, ny : int
        At least 1.
    nu : int
        At least 0.
    rng : numpy.random.Generator
    spectral_radius : float, default 0.9
        Positive.
    noise_scale : float, default 0.1

    Returns
    -------
    LinearStateSpace

    Raises
    ------
    ValueError
        For ``nx < 1``, ``ny < 1``, ``nu < 0`` or a non-positive ``spectral_radius``.

    Examples
    --------
    >>> import numpy as np
    >>> model = random_model(3, 2, 1, np.random.default_rng(0), spectral_radius=0.8)
    >>> model.nx, model.ny, model.nu
    (3, 2, 1)
    >>> round(float(np.max(np.abs(np.linalg.eigvals(model.A)))), 10)
    0.8
    """
    for name, value in (("nx", nx), ("ny", ny)):
        if int(value) < 1:
            raise ValueError(f"{name} must be at least 1; got {value}")
    if int(nu) < 0:
        raise ValueError(f"nu must be non-negative; got {nu}")
    if not 0 < spectral_radius:
        raise ValueError(f"spectral_radius must be positive; got {spectral_radius}")
    A = rng.normal(size=(nx, nx))
    A *= spectral_radius / _checks.spectral_radius(A)
    C = rng.normal(size=(ny, nx))
    B = rng.normal(size=(nx, nu)) if nu else None
    L = rng.normal(size=(nx, nx))
    Q = noise_scale * L @ L.T
    R = np.diag(rng.uniform(0.1, 1.0, ny))
    return LinearStateSpace(A, C, Q, R, B=B, x0_mean=rng.normal(size=nx), P0=np.eye(nx))


def desired_variable(x, Sigma_e, rng):
    """The noisy measurement of the state available for identification, :math:`z_k = x_k + e_k` (5.2c).

    Parameters
    ----------
    x : array_like, shape (N, nx)
    Sigma_e : array_like, shape (nx, nx)
        Covariance of the white noise ``e`` (positive semidefinite).
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (N, nx)
        ``x + e``.

    Raises
    ------
    ValueError
        When ``x`` is not 2-D or ``Sigma_e`` is not an (nx, nx) covariance.

    Examples
    --------
    >>> import numpy as np
    >>> z = desired_variable(np.zeros((10000, 1)), [[0.25]], np.random.default_rng(0))
    >>> z.shape, round(float(z.std()), 2)
    ((10000, 1), 0.5)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"x must have shape (N, nx); got {x.shape}")
    Sigma_e = np.asarray(Sigma_e, dtype=float)
    if Sigma_e.shape != (x.shape[1],) * 2:
        raise ValueError(f"Sigma_e must have shape ({x.shape[1]}, {x.shape[1]}); got {Sigma_e.shape}")
    Sigma_e = check_covariance(Sigma_e, "Sigma_e")
    return x + _noise(Sigma_e, (x.shape[0],), rng)


def stationary_initial(model):
    """The model with its stationary initial condition: mean zero, :math:`P_0 = A P_0 A^\\top + GQG^\\top`.

    Returns
    -------
    LinearStateSpace
        A copy of ``model`` with ``x0_mean = 0`` and that ``P0``.

    Raises
    ------
    ValueError
        For a time-varying model or an ``A`` of spectral radius at least one.

    Examples
    --------
    The stationary variance of :math:`x_{k+1} = 0.9 x_k + w_k`, :math:`w_k \\sim N(0, 1)`, is
    :math:`1/(1 - 0.81)`:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> print(model.x0_mean, np.round(model.P0, 6), round(1 / 0.19, 6))
    [0.] [[5.263158]] 5.263158
    """
    import scipy.linalg as sla

    if not model.time_invariant:
        raise ValueError("a stationary initial condition needs a time-invariant model")
    A, _, _, _, G, Q, _ = model.at(0)
    if _checks.spectral_radius(A) >= 1:
        raise ValueError("a stationary initial condition needs a stable A (spectral radius < 1)")
    P0 = sla.solve_discrete_lyapunov(A, G @ Q @ G.T)
    return model.with_initial(np.zeros(model.nx), _checks.symmetrize(P0))
