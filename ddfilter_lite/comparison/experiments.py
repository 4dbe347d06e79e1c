"""The experiments of thesis Chapter 7 and one Monte-Carlo replica of them.

An :class:`Experiment` holds the true system, the noise of the desired-variable
measurement, the sizes of the identification and validation sets and the input. Its
definitions come from ``data/ch07_univariate.json`` (Section 7.1, Table 7.1; the printed
noise values are standard deviations, see the errata) and ``data/ch07_aerospace.json``
(Section 7.2, Eqs. 7.21-7.23; covariance matrices).

:func:`run_replica` is one replica of Section 7.1.2: simulate ``N = N_ID + N_VL`` samples,
fit every solution of Section 7.1.3 on the identification set, run each filter over the
outputs and score it on the validation set with the NRMSE fit (7.20) against the true
desired variable (the "ground truth" the thesis scores against): the state, or ``z = C2 x`` for an
experiment with a ``C2`` (every solution then estimates ``z``, see :func:`run_replica`). Every solution ends as a
:class:`~ddfilter_lite.foundations.kalman.SteadyStateFilter` (Eq. 7.7), so one function applies and
scores them all. A solution that fails (a solver error, a DARE without a stabilizing
solution, an unstable filter) is recorded as failed with its reason; the others go on.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from ddfilter_lite import _checks, thesis_data
from ddfilter_lite.comparison.metrics import filter_fit, nrmse_fit, snr
from ddfilter_lite.comparison.solutions import REGISTRY, ReplicaData
from ddfilter_lite.engine.results import array_name
from ddfilter_lite.engine.runner import map_replicas
from ddfilter_lite.foundations.kalman import SteadyStateFilter, steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, desired_variable, simulate, stationary_initial
from ddfilter_lite.standard.datasets import SimulatedIdentification, simulate_identification
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["SOLUTIONS", "Experiment", "univariate_experiment", "aerospace_experiment", "multisine",
           "run_replica", "replica_layout", "refilter", "FILTER_STARTS", "check_solutions",
           "ExperimentReplica", "STATE_SOLUTIONS", "STANDARD_SOLUTIONS", "filter_order",
           "check_experiment_solutions", "score_z"]

#: The solutions compared in Section 7.1.3, in the thesis's order, plus ARX (Section 7.1.6): the names of
#: the registry (:data:`ddfilter_lite.comparison.solutions.REGISTRY`).
SOLUTIONS = tuple(REGISTRY)
#: Where the filters start: over the whole record (the book's default, scored on the validation
#: set), or at ``k = N_ID`` from a zero estimate, as (7.19b) and (7.24b) write them.
FILTER_STARTS = ("record", "validation")


def multisine(n, n_sinusoids=10, band=(0.0, 1.0), amplitude=0.1, phase_seed=7421):
    """A periodic multisine of period ``n`` scaled to ``[-amplitude, amplitude]``.

    ``n_sinusoids`` harmonics of ``1/n`` spread evenly over ``band`` (fractions of the Nyquist
    frequency), with phases drawn once from ``phase_seed``: the same input in every replica,
    as an identification experiment would use (in the spirit of MATLAB's ``idinput(n, 'sine')``).

    Returns
    -------
    ndarray, shape (n, 1)

    Examples
    --------
    >>> import numpy as np
    >>> u = multisine(200)
    >>> u.shape, round(float(np.max(np.abs(u))), 10), bool(np.allclose(multisine(200), u))
    ((200, 1), 0.1, True)
    """
    n = int(n)
    lo, hi = band
    if not 0 <= lo < hi <= 1:
        raise ValueError(f"band must satisfy 0 <= lo < hi <= 1 (fractions of Nyquist); got {band}")
    harmonics = np.unique(np.round(np.linspace(max(lo * n / 2, 1), hi * n / 2 - 1, n_sinusoids)).astype(int))
    phases = np.random.default_rng(phase_seed).uniform(0, 2 * np.pi, harmonics.size)
    k = np.arange(n)[:, None]
    u = np.sin(2 * np.pi * k * harmonics / n + phases).sum(axis=1)
    return (amplitude * u / np.max(np.abs(u)))[:, None]


@dataclass(frozen=True)
class Experiment:
    """One experiment of Chapter 7: the true system, the measured desired variable, the sizes and the input.

    The desired variable is :math:`z_k = C_2 x_k` (the whole state when ``C2`` is ``None``, as in every
    experiment of the thesis). On the identification set (the first ``n_id`` samples) it is measured with
    white noise, :math:`z_k + e_k`, :math:`e_k \\sim N(0, \\Sigma_e)` (Eq. 5.2c); the solutions are scored on
    the validation set (the next ``n_vl`` samples) against the noise-free :math:`C_2 x_k`.

    Every value is in the units of the system's own signals (the state, the outputs ``y``, the input
    ``u``; Chapter 7's systems are dimensionless); sizes are in samples. Every noise value is a
    **covariance** (a variance for one component), never a standard deviation: Table 7.1 prints standard
    deviations, which :func:`univariate_experiment` squares.

    Two settings are the book's choices, not the thesis's, and can be changed with
    :meth:`variant`: ``direct_barrier`` (the OE fit of the Direct solution keeps its filter
    stable with the barrier of :func:`~ddfilter_lite.direct.oe.fit_oe`; the thesis's fit has
    none) and ``filter_start`` (one of :data:`FILTER_STARTS`).

    Parameters
    ----------
    name : str
        Non-empty; names the stored results (``results_dir/<name>-<fingerprint>``).
    model : LinearStateSpace
        The true system :math:`x_{k+1} = A x_k + B u_k + G w_k`, :math:`y_k = C x_k + v_k` with the
        covariances ``Q`` of ``w`` and ``R`` of ``v`` (covariances, not standard deviations) and its
        initial condition (``x0_mean``, ``P0``; :func:`~ddfilter_lite.foundations.models.stationary_initial`
        gives the stationary one). Time invariant: ``nx`` states, ``ny`` outputs, ``nu`` inputs.
    Sigma_e : array_like, shape (nz, nz)
        **Covariance** of the noise ``e`` on the measured desired variable (symmetric, positive
        semidefinite); ``nz = nx`` when ``C2`` is ``None``. A scalar is accepted when ``nz = 1``.
    n_id : int
        Samples of the identification set ``N_ID`` (at least 1), where ``y``, ``u`` and the measured
        ``z`` are known.
    n_vl : int
        Samples of the validation set ``N_VL`` (at least 2), on which the filters are scored.
    u : array_like, shape (n_id + n_vl, nu), optional
        The input, the same in every replica; required exactly when the model has an input
        (``nu > 0``, a ``B`` with columns), ``None`` otherwise.
    snr_label : float, optional
        The signal-to-noise ratio the experiment is labelled with (Table 7.1's ``SNR``); a label only.
    source : str
        Where the definition comes from (shown in reports and stored with the results).
    direct_barrier : bool, default True
        Whether the Direct solution's OE fit keeps its filter stable with the barrier.
    filter_start : str, default "record"
        One of :data:`FILTER_STARTS`.
    C2 : array_like, shape (nz, nx), optional
        The desired variable :math:`z = C_2 x`. ``None`` (the default) is the whole state, the
        identity; the thesis's experiments use it.
    Sigma_x : array_like, shape (nx, nx), optional
        **Covariance** of the noise on a measurement of the whole state in the identification set,
        from which the standard solutions identify ``A`` and ``C`` (instrumental variables need the
        state; Direct fits the measured ``z`` only). Needed for the standard solutions when ``C2``
        is given and is not the identity; with the identity (or ``None``) the measured ``z`` is that
        measurement and ``Sigma_x`` must be ``None``.

    Raises
    ------
    TypeError, ValueError
        At construction, naming the field and what it expects: a shape that does not match the
        model, a ``Sigma_e`` or ``Sigma_x`` that is not a symmetric positive semidefinite matrix, a size
        that is not a whole number in range, an input missing, present without ``B`` or of the wrong shape.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> experiment.n, experiment.nz, experiment.variant(direct_barrier=False).name
    (600, 1, 'demo[no barrier]')
    >>> tr, z = experiment.simulate(np.random.default_rng(0))
    >>> tr.x.shape, z.shape
    ((600, 1), (300, 1))
    >>> Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=0)
    Traceback (most recent call last):
        ...
    ValueError: Experiment field n_vl: expected a whole number of samples of at least 2; got 0
    """

    name: str
    model: LinearStateSpace
    Sigma_e: np.ndarray
    n_id: int
    n_vl: int
    u: np.ndarray | None = field(default=None, repr=False)
    snr_label: float | None = None
    source: str = ""
    direct_barrier: bool = True
    filter_start: str = "record"
    C2: np.ndarray | None = None
    Sigma_x: np.ndarray | None = None

    def __post_init__(self):
        _validate(self)

    @property
    def n(self):
        return self.n_id + self.n_vl

    @property
    def nz(self):
        """Size of the desired variable ``z = C2 x``."""
        return self.model.nx if self.C2 is None else self.C2.shape[0]

    @property
    def z_is_state(self):
        """Whether the desired variable is the whole state (``C2`` is ``None`` or the identity)."""
        return self.C2 is None or _is_identity(self.C2)

    @property
    def measures_state(self):
        """Whether the identification set holds a measurement of the whole state (what the standard solutions need)."""
        return self.z_is_state or self.Sigma_x is not None

    def desired(self, x):
        """The noise-free desired variable ``C2 x`` of a state trajectory ``x`` of shape (N, nx)."""
        return x if self.C2 is None else x @ self.C2.T

    def variant(self, direct_barrier=None, filter_start=None):
        """The same experiment (same data for the same seed) with other settings of the book's choices.

        The name gains a suffix naming what changed, e.g. ``"aerospace[no barrier]"`` or
        ``"aerospace[start N_ID]"``, so stored results of the variants never mix.
        """
        changes, tags = {}, []
        if direct_barrier is not None and bool(direct_barrier) != self.direct_barrier:
            changes["direct_barrier"] = bool(direct_barrier)
            tags.append("barrier" if direct_barrier else "no barrier")
        if filter_start is not None and filter_start != self.filter_start:
            changes["filter_start"] = filter_start
            tags.append("start N_ID" if filter_start == "validation" else "start 0")
        if not changes:
            return self
        return replace(self, name=f"{self.name}[{', '.join(tags)}]", **changes)

    def identification(self, rng):
        """One realization by :func:`~ddfilter_lite.standard.datasets.simulate_identification`:
        the identification set (``N_ID`` samples) and the trajectory of all ``N`` samples.

        With a ``C2``, the set's ``z`` is the measured ``C2 x + e`` (see :meth:`identification_sets`).
        """
        if self.C2 is None:   # the thesis's draws, as they always were
            return simulate_identification(self.model, self.n, self.Sigma_e, rng, u=self.u, n_id=self.n_id)
        data, _, tr = self.identification_sets(rng)
        return SimulatedIdentification(data, tr)

    def identification_sets(self, rng):
        """One realization: the identification set of the measured ``z``, that of the measured state, the trajectory.

        Without ``C2`` both sets are the one of
        :func:`~ddfilter_lite.standard.datasets.simulate_identification` (the thesis's draws). With
        one, the trajectory is drawn, then the noise of ``z`` (``Sigma_e``), then, with ``Sigma_x``, the
        noise of the state measurement; the state set is the ``z`` set when ``C2`` is the identity and
        ``None`` when there is no state measurement.
        """
        if self.C2 is None:
            data, tr = simulate_identification(self.model, self.n, self.Sigma_e, rng, u=self.u, n_id=self.n_id)
            return data, data, tr
        tr = simulate(self.model, self.n, rng, u=self.u)
        n_id = self.n_id
        u_id = tr.u[:n_id] if self.model.nu else None
        data = IdentificationData(tr.y[:n_id], desired_variable(self.desired(tr.x[:n_id]), self.Sigma_e, rng), u_id)
        if self.Sigma_x is not None:
            state = IdentificationData(tr.y[:n_id], desired_variable(tr.x[:n_id], self.Sigma_x, rng), u_id)
        else:
            state = data if self.z_is_state else None
        return data, state, tr

    def simulate(self, rng):
        """One realization: trajectory of ``N`` samples and the measured desired variable on the identification set."""
        data, tr = self.identification(rng)
        return tr, data.z


def _is_identity(M):
    return M.shape[0] == M.shape[1] and np.array_equal(M, np.eye(M.shape[0]))


def _field_error(name, expected, got):
    return ValueError(f"Experiment field {name}: expected {expected}; got {got}")


def _validate(e):
    """The checks of :class:`Experiment` at construction; arrays are stored as float arrays (values unchanged)."""
    if not isinstance(e.name, str) or not e.name:
        raise TypeError(f"Experiment field name: expected a non-empty string; got {e.name!r}")
    if not isinstance(e.model, LinearStateSpace):
        raise TypeError(f"Experiment field model: expected a LinearStateSpace; got {type(e.model).__name__}")
    model = e.model
    if not model.time_invariant:
        raise _field_error("model", "a time-invariant LinearStateSpace", "a time-varying one")
    nx, nu = model.nx, model.nu
    for fname, low in (("n_id", 1), ("n_vl", 2)):
        v = getattr(e, fname)
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < low:
            raise _field_error(fname, f"a whole number of samples of at least {low}", repr(v))
    if e.C2 is not None:
        C2 = _float_array(e.C2, "C2")
        if C2.ndim == 1:
            C2 = C2[None, :]
        if C2.ndim != 2 or C2.shape[1] != nx or C2.shape[0] < 1:
            raise _field_error("C2", f"a matrix of shape (nz, nx) = (nz, {nx}) (z = C2 x)", f"shape {C2.shape}")
        object.__setattr__(e, "C2", C2)
    nz = e.nz
    object.__setattr__(e, "Sigma_e", _cov_field(e.Sigma_e, "Sigma_e", nz,
                                                "the covariance of the noise on the measured z"))
    if e.Sigma_x is not None:
        if e.z_is_state:
            raise _field_error("Sigma_x", "None when z is the whole state (C2 None or the identity: the measured z "
                               "is the state measurement)", "a matrix")
        object.__setattr__(e, "Sigma_x", _cov_field(e.Sigma_x, "Sigma_x", nx,
                                                    "the covariance of the noise on the state measurement"))
    if e.u is None:
        if nu:
            raise _field_error("u", f"an input of shape (n_id + n_vl, nu) = ({e.n}, {nu}): the model has B with "
                               f"{nu} column(s)", "None")
    else:
        u = _float_array(e.u, "u")
        if not nu:
            raise _field_error("u", "None: the model has no input (no B)", f"an array of shape {u.shape}")
        if u.shape != (e.n, nu):
            raise _field_error("u", f"shape (n_id + n_vl, nu) = ({e.n}, {nu})", f"shape {u.shape}")
        _checks.finite(u, "Experiment field u", rows=True)
        object.__setattr__(e, "u", u)
    if e.snr_label is not None:
        try:
            ok = np.isfinite(float(e.snr_label))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise _field_error("snr_label", "a finite number or None", repr(e.snr_label))
    if not isinstance(e.source, str):
        raise TypeError(f"Experiment field source: expected a string; got {e.source!r}")
    if e.filter_start not in FILTER_STARTS:
        raise ValueError(f"filter_start must be one of {FILTER_STARTS}; got {e.filter_start!r}")
    if not isinstance(e.direct_barrier, (bool, np.bool_)):
        raise ValueError(f"direct_barrier must be True or False; got {e.direct_barrier!r}")


def _float_array(value, name):
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _field_error(name, "an array of real numbers", repr(value)[:80]) from None


def _cov_field(value, name, size, what):
    M = _float_array(value, name)
    if M.ndim == 0 and size == 1:
        M = M.reshape(1, 1)
    if M.shape != (size, size):
        raise _field_error(name, f"{what}, a matrix of shape ({size}, {size})", f"shape {M.shape}")
    try:
        _checks.covariance(M, name)
    except ValueError as exc:
        raise _field_error(name, f"{what}, symmetric positive semidefinite", str(exc)) from None
    return M


def univariate_experiment(name, n_id=None):
    """Experiment ``"E1"`` .. ``"E6"`` of Table 7.1 (noise values read as standard deviations).

    ``n_id`` overrides the identification size (for sweeps beyond the thesis's grid); the
    experiment is then named ``"<name>@N<n_id>"``.

    Examples
    --------
    >>> e = univariate_experiment("E1")
    >>> e.name, e.model.nx, e.n == e.n_id + e.n_vl
    ('E1', 1, True)
    >>> univariate_experiment("E1", n_id=200).name
    'E1@N200'
    """
    table = thesis_data.load("ch07_univariate")
    if name not in table["experiments"]:
        raise KeyError(f"no experiment {name!r}; Table 7.1 has {sorted(table['experiments'])}")
    e = table["experiments"][name]
    s = table["system"]
    model = stationary_initial(LinearStateSpace([[s["A"]]], [[s["C"]]], [[e["Q"] ** 2]], [[e["R"] ** 2]]))
    size = int(e["N_ID"]) if n_id is None else _size(n_id)
    label = name if n_id is None else f"{name}@N{size}"
    # the desired variable of (7.3): z = C2 x with C2 = 1, the whole state (C2 None: the thesis's computation)
    c2 = float(s.get("C2", 1.0))
    return Experiment(label, model, np.array([[e["Sigma_e"] ** 2]]), size, int(table["N_VL"]),
                      snr_label=float(e["SNR"]), source="Table 7.1 (values read as standard deviations)",
                      C2=None if c2 == 1.0 else np.array([[c2]]))


def _size(n_id):
    n_id = int(n_id)
    if n_id < 10:
        raise ValueError(f"n_id must be at least 10 samples; got {n_id}")
    return n_id


def aerospace_experiment(n_id=None):
    """The multivariate example with input of Section 7.2 (Eqs. 7.21-7.23, covariance matrices).

    ``n_id`` overrides the identification size; the multisine then keeps a period equal to
    the record length ``n_id + N_VL``, as Section 7.2 prescribes.

    Examples
    --------
    >>> e = aerospace_experiment()
    >>> (e.model.nx, e.model.ny, e.model.nu), e.u.shape == (e.n, 1)
    ((3, 1, 1), True)
    """
    d = thesis_data.load("ch07_aerospace")
    A, B, C = np.array(d["A"]), np.array(d["B"]), np.array(d["C"])
    Q, R = np.array(d["Q"]), np.array(d["R"])
    P0 = stationary_initial(LinearStateSpace(A, C, Q, R)).P0
    model = LinearStateSpace(A, C, Q, R, B=B, x0_mean=np.zeros(3), P0=P0)
    inp = d["input"]
    size = int(d["N_ID"]) if n_id is None else _size(n_id)
    n = size + int(d["N_VL"])
    if n_id is None and inp["period"] != n:
        raise ValueError(f"the multisine period {inp['period']} must equal N = {n} (Section 7.2)")
    u = multisine(n, inp["n_sinusoids"], tuple(inp["band"]), inp["range"][1], inp["phase_seed"])
    label = "aerospace" if n_id is None else f"aerospace@N{size}"
    return Experiment(label, model, np.array(d["Sigma_e"]), size, int(d["N_VL"]), u=u,
                      source="Eqs. (7.21)-(7.23), read as covariance matrices")


def replica_layout(experiment):
    """Names and shapes of the arrays one replica returns (for preallocated storage).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> layout = replica_layout(experiment)
    >>> layout["fit_Baseline"], layout["theta_Direct"], layout["Q"]
    ((1,), (2,), (1, 1))
    """
    nx, ny, nu, nz = experiment.model.nx, experiment.model.ny, experiment.model.nu, experiment.nz
    layout = {"snr_y": (ny,), "snr_z": (nz,), "A": (nx, nx), "C": (ny, nx), "Q": (nx, nx), "R": (ny, ny)}
    for sol in SOLUTIONS:
        order = filter_order(experiment, sol)
        layout[array_name("fit", sol)] = (nz,)
        layout[array_name("theta", sol)] = (order * (order + ny + nu),)
    layout["optimality_Direct"] = ()  # relative offset of the OE fit (DirectFit.optimality)
    layout["gradient_Direct"] = ()  # its gradient norm (DirectFit.gradient_norm)
    layout["nfev_Direct"] = ()  # its residual evaluations
    return layout


#: The solutions whose filter estimates the whole state (the Baseline's and the standard ones): they estimate
#: ``z = C2 x`` as ``C2`` times their state estimate. The others (Direct, Direct ARX) fit ``z`` itself.
STATE_SOLUTIONS = ("Baseline", "Standard QR", "Standard QhatRhat")
#: The solutions identified from a measurement of the whole state (instrumental variables, Section 5.2).
STANDARD_SOLUTIONS = ("Standard QR", "Standard QhatRhat")


def filter_order(experiment, solution):
    """States of a solution's filter: ``nx`` for the state-estimating solutions, ``nz`` for those fitting ``z``.

    Examples
    --------
    >>> e = univariate_experiment("E1")
    >>> filter_order(e, "Baseline"), filter_order(e, "Direct")
    (1, 1)
    """
    return experiment.model.nx if solution in STATE_SOLUTIONS else experiment.nz


def check_experiment_solutions(experiment, solutions):
    """``solutions`` checked (:func:`check_solutions`) and possible for ``experiment``.

    The standard solutions identify ``A`` and ``C`` from a measurement of the whole state; an
    experiment whose ``z = C2 x`` is not the state and that has no ``Sigma_x`` has none.

    Raises
    ------
    ValueError
        Naming the standard solutions asked for and what is missing.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.6, 0.5], [0.0, 0.9]], C=[[1.0, 0.0]], Q=0.1 * np.eye(2),
    ...                                             R=[[0.1]]))
    >>> e = Experiment("z=x2", model, [[0.01]], 300, 300, C2=[[0.0, 1.0]])
    >>> check_experiment_solutions(e, ("Baseline", "Direct"))
    ('Baseline', 'Direct')
    >>> check_experiment_solutions(e, "Standard QR")
    Traceback (most recent call last):
        ...
    ValueError: solutions ['Standard QR'] identify A and C from a measurement of the whole state, and experiment 'z=x2' measures only z = C2 x: give its Sigma_x (the covariance of the noise on a state measurement) or leave them out of solutions
    """
    solutions = check_solutions(solutions)
    if not experiment.measures_state:
        asked = [s for s in solutions if s in STANDARD_SOLUTIONS]
        if asked:
            raise ValueError(f"solutions {asked} identify A and C from a measurement of the whole state, and "
                             f"experiment {experiment.name!r} measures only z = C2 x: give its Sigma_x (the covariance "
                             "of the noise on a state measurement) or leave them out of solutions")
    return solutions


def run_replica(experiment, rng, baseline=None, solutions=SOLUTIONS, als_lags=15):
    """One Monte-Carlo replica: simulate, fit each solution, filter, score (Sections 7.1.2-7.1.7).

    Every solution estimates the desired variable ``z = C2 x`` (the whole state when ``C2`` is ``None``):
    the Baseline and the standard solutions as ``C2`` times their filter's state estimate (the standard
    solutions identified from the state measurement, see :class:`Experiment`'s ``Sigma_x``), Direct and
    Direct ARX by fitting the measured ``z`` on the identification set. Each is scored with the NRMSE fit
    (7.20) against the noise-free ``C2 x`` on the validation set.

    Parameters
    ----------
    experiment : Experiment
    rng : numpy.random.Generator
    baseline : SteadyStateFilter, optional
        The Baseline filter (computed from the true model when not given).
    solutions : sequence of str
        A subset of :data:`SOLUTIONS`.
    als_lags : int, default 15

    Returns
    -------
    values : dict of ndarray
        The arrays of :func:`replica_layout`; NaN where a solution failed.
    failures : dict
        Solution name -> ``"ErrorType: message"`` for the solutions that failed.

    Examples
    --------
    Every solution is fitted and scored on one record; the Baseline is the true model's filter:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> values, failures = run_replica(experiment, np.random.default_rng(0))
    >>> failures
    {}
    >>> sorted(k for k in values if k.startswith("fit_"))
    ['fit_Baseline', 'fit_Direct', 'fit_Direct_ARX', 'fit_Standard_QR', 'fit_Standard_QhatRhat']
    >>> bool(values["fit_Baseline"][0] > 0)
    True
    """
    solutions = check_experiment_solutions(experiment, solutions)
    if experiment.C2 is not None:
        return _run_replica_z(experiment, rng, baseline, solutions, als_lags)
    layout = replica_layout(experiment)
    values = {k: np.full(shape, np.nan) for k, shape in layout.items()}
    failures = {}
    model = experiment.model
    tr, z = experiment.simulate(rng)
    n_id = experiment.n_id
    vl = slice(n_id, None)
    values["snr_y"] = snr(tr.x[vl] @ model.C.T, tr.v[vl])  # (7.4a) on the validation set
    values["snr_z"] = snr(tr.x[:n_id], z - tr.x[:n_id])  # (7.4b): e exists on the identification set only
    u = tr.u if model.nu else None
    data = IdentificationData(tr.y[:n_id], z, u[:n_id] if u is not None else None)
    replica = ReplicaData(data, model, direct_barrier=experiment.direct_barrier, als_lags=als_lags,
                          baseline_filter=baseline, values=values)
    _fit_solutions(replica, solutions, values, failures, lambda name, flt: _score(experiment, flt, tr, u))
    return values, failures


def _run_replica_z(experiment, rng, baseline, solutions, als_lags):
    """:func:`run_replica` for an experiment with a ``C2``: the same steps with ``z = C2 x``.

    With ``C2`` the identity it draws and computes the same numbers as the path without ``C2``
    (``x @ I.T`` is ``x`` exactly, and the scoring is the same compiled pass).
    """
    layout = replica_layout(experiment)
    values = {k: np.full(shape, np.nan) for k, shape in layout.items()}
    failures = {}
    model = experiment.model
    data, state, tr = experiment.identification_sets(rng)
    n_id = experiment.n_id
    vl = slice(n_id, None)
    zt = experiment.desired(tr.x)
    values["snr_y"] = snr(tr.x[vl] @ model.C.T, tr.v[vl])  # (7.4a) on the validation set
    values["snr_z"] = snr(zt[:n_id], data.z - zt[:n_id])  # (7.4b) for z = C2 x: e exists on the identification set
    u = tr.u if model.nu else None
    replica = ReplicaData(data, model, direct_barrier=experiment.direct_barrier, als_lags=als_lags,
                          baseline_filter=baseline, values=values, state_data=state)
    _fit_solutions(replica, solutions, values, failures,
                   lambda name, flt: score_z(experiment, flt, tr, u, name in STATE_SOLUTIONS))
    return values, failures


def _fit_solutions(replica, solutions, values, failures, score):
    """Design each of ``solutions`` on ``replica`` in the thesis's order and score it with ``score(name, filter)``.

    Each solution's ``theta`` and fit go into ``values``; a solution that raises is recorded in
    ``failures`` (never silent, never fatal to the other solutions).
    """
    for name, solution in REGISTRY.items():   # the thesis's order; one scoring for every filter
        if name not in solutions:
            continue
        try:
            flt = solution(replica).require_stable()
            values[array_name("theta", name)] = flt.theta.ravel()
            values[array_name("fit", name)] = score(name, flt)
        except Exception as exc:  # recorded, never silent, never fatal to the other solutions
            failures[name] = f"{type(exc).__name__}: {exc}"


def check_solutions(solutions, known=SOLUTIONS):
    """``solutions`` as a tuple of distinct names of ``known``; ``None`` is all of them, a string is one name.

    Raises
    ------
    TypeError
        When ``solutions`` is not a string or a sequence of strings.
    ValueError
        For an empty selection, a repeated name or a name ``known`` does not have (named, with the choices).

    Examples
    --------
    >>> check_solutions("Baseline"), check_solutions(None) == SOLUTIONS
    (('Baseline',), True)
    >>> check_solutions(["Direct", "Foo"])
    Traceback (most recent call last):
        ...
    ValueError: unknown solution 'Foo'; choose from ('Baseline', 'Standard QR', 'Standard QhatRhat', 'Direct', 'Direct ARX')
    """
    if solutions is None:
        return tuple(known)
    if isinstance(solutions, str):
        solutions = (solutions,)
    try:
        names = tuple(solutions)
    except TypeError:
        raise TypeError(f"solutions must be a name or a sequence of names; got {solutions!r}") from None
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"solutions must be names (strings); got {name!r} in {solutions!r}")
        if name not in known:
            raise ValueError(f"unknown solution {name!r}; choose from {tuple(known)}")
    if not names:
        raise ValueError(f"solutions must name at least one solution; choose from {tuple(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"solutions names a solution twice: {names}")
    return names


class ExperimentReplica:
    """The replica kernel of a Chapter 7 run for the Monte-Carlo engine: ``kernel(rng, i) -> (values, failures)``.

    One call is :func:`run_replica` of ``experiment`` with ``solutions``; the Baseline filter (the true
    model's) is computed once per process. :meth:`definition` describes the experiment for the stored
    run's fingerprint and manifest.

    Examples
    --------
    >>> import numpy as np
    >>> kernel = ExperimentReplica(univariate_experiment("E1"), ("Baseline",))
    >>> values, failures = kernel(np.random.default_rng(0), 0)
    >>> failures, kernel.definition()["n_id"] == univariate_experiment("E1").n_id
    ({}, True)
    """

    def __init__(self, experiment, solutions):
        self.experiment, self.solutions = experiment, check_experiment_solutions(experiment, solutions)
        self._baseline = None

    def layout(self):
        """Names and shapes of the stored arrays (:func:`replica_layout`)."""
        return replica_layout(self.experiment)

    def __call__(self, rng, i):
        if self._baseline is None:
            self._baseline = steady_state_kalman(self.experiment.model).filter
        return run_replica(self.experiment, rng, baseline=self._baseline, solutions=self.solutions)

    def __getstate__(self):   # a worker computes its own Baseline
        return {"experiment": self.experiment, "solutions": self.solutions, "_baseline": None}

    def definition(self):
        """The experiment as JSON-ready data: sizes, the book's settings and the true model's matrices."""
        e, m = self.experiment, self.experiment.model
        return {"experiment": e.name, "n_id": e.n_id, "n_vl": e.n_vl, "direct_barrier": bool(e.direct_barrier),
                "filter_start": e.filter_start, "source": e.source,
                "model": {k: np.asarray(getattr(m, k)).tolist() for k in ("A", "B", "C", "Q", "R")},
                "Sigma_e": np.asarray(e.Sigma_e).tolist(),
                "input": None if e.u is None else f"{np.shape(e.u)} samples",
                **({} if e.C2 is None else {"C2": e.C2.tolist()}),
                **({} if e.Sigma_x is None else {"Sigma_x": e.Sigma_x.tolist()})}

    def definition_bytes(self):
        """The experiment's arrays, bytes for bytes (the fingerprint's exact part)."""
        e, m = self.experiment, self.experiment.model
        parts = [np.ascontiguousarray(a).tobytes() for a in (m.A, m.B, m.C, m.Q, m.R, e.Sigma_e)]
        if e.u is not None:
            parts.append(np.ascontiguousarray(e.u).tobytes())
        for name, extra in (("C2", e.C2), ("Sigma_x", e.Sigma_x)):   # absent from the thesis's runs (unchanged)
            if extra is not None:
                parts.append(name.encode() + np.ascontiguousarray(extra).tobytes())
        return b"".join(parts)


def score_z(experiment, flt, tr, u, estimates_state):
    """NRMSE fit (7.20) of ``z = C2 x`` on the validation set for a filter of the state or of ``z``.

    ``estimates_state``: the filter estimates the whole state (``z`` is ``C2`` times its estimate),
    else it estimates ``z`` itself. Without ``C2`` or with the identity, this is :func:`_score`.

    Examples
    --------
    The Baseline's state estimate scored on ``z = x2``, against the fit computed by hand:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison.metrics import nrmse_fit
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> model = stationary_initial(LinearStateSpace(A=[[0.6, 0.5], [0.0, 0.9]], C=[[1.0, 0.0]], Q=0.1 * np.eye(2),
    ...                                             R=[[0.1]]))
    >>> e = Experiment("z=x2", model, [[0.01]], 300, 300, C2=[[0.0, 1.0]])
    >>> tr, _ = e.simulate(np.random.default_rng(0))
    >>> flt = steady_state_kalman(model).filter
    >>> by_hand = nrmse_fit(tr.x[300:, 1:], flt.apply(tr.y)[300:, 1:])
    >>> bool(np.allclose(score_z(e, flt, tr, None, estimates_state=True), by_hand))
    True
    """
    if experiment.z_is_state or not estimates_state:
        return filter_fit(flt, tr.y, experiment.desired(tr.x), experiment.n_id, u,
                          restart=experiment.filter_start != "record")
    n_id = experiment.n_id
    if experiment.filter_start == "record":
        x_hat = flt.apply(tr.y, u)[n_id:]
    else:
        x_hat = flt.apply(tr.y[n_id:], None if u is None else u[n_id:], u_prev=None if u is None else u[n_id - 1])
    return nrmse_fit(experiment.desired(tr.x[n_id:]), experiment.desired(x_hat))


def _score(experiment, flt, tr, u):
    """NRMSE fit (7.20) on the validation set of the filter ``flt`` applied as ``experiment.filter_start`` says.

    ``"record"``: over the whole record, scored on the validation set; ``"validation"``: from
    zero at k = N_ID, on the validation data only (7.19b, 7.24b), the input before it known.
    """
    return filter_fit(flt, tr.y, tr.x, experiment.n_id, u, restart=experiment.filter_start != "record")


def refilter(experiment, results, seed, filter_start, n_workers=1):
    """The stored filters of a run scored again with another start of the filters.

    Replica ``i`` is simulated again from child ``i`` of ``SeedSequence(seed)`` (the data of
    :func:`~ddfilter_lite.comparison.montecarlo.run_experiment`), and every solution's stored
    filter :math:`\\theta` (Eq. 6.18) is applied as ``filter_start`` says and scored. Nothing is
    fitted again, so the filters are exactly those of the run; failed solutions stay failed.

    Parameters
    ----------
    experiment : Experiment
        The experiment of the run.
    results : ExperimentResults
        Its stored results (:func:`~ddfilter_lite.comparison.montecarlo.run_experiment`).
    seed : int or sequence of int
        The seed of the run.
    filter_start : str
        One of :data:`FILTER_STARTS`.
    n_workers : int, default 1
        Worker processes (:mod:`~ddfilter_lite.engine.backends`); the result is the same for any count.

    Returns
    -------
    ExperimentResults
        A copy of ``results`` named after the variant, with the fit arrays recomputed.

    Raises
    ------
    ValueError
        For an unknown ``filter_start``, or when the re-simulated data are not those of the run
        (another seed or experiment: the stored signal-to-noise ratios do not match).

    Examples
    --------
    The filters of a stored run scored again from a zero estimate at ``k = N_ID``:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> import tempfile
    >>> from ddfilter_lite.comparison import run_experiment
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     res = run_experiment(experiment, 2, 1, folder, solutions=("Baseline", "Direct ARX"), progress=False)
    ...     again = refilter(experiment, res, 1, "validation")
    >>> again.experiment, again.fit("Baseline").shape, bool(np.all(np.isfinite(again.fit("Baseline"))))
    ('demo[start N_ID]', (2, 1), True)
    """
    n_workers = _checks.worker_count(n_workers)
    variant = experiment.variant(filter_start=filter_start)
    stored = {"snr_y": results.arrays["snr_y"],
              **{sol: results.arrays[array_name("theta", sol)] for sol in results.solutions}}
    # replica i: child i of SeedSequence(seed), as run_experiment draws it; a worker's ValueError (another
    # seed or experiment) is raised here, as in one process
    score = partial(_refilter_replica, experiment, variant, stored, tuple(results.solutions), seed, results.experiment)
    scored, _, _ = map_replicas(score, results.n, seed, n_workers=n_workers, catch=False,
                                block_size=-(-results.n // (4 * n_workers)))
    arrays = {k: v.copy() for k, v in results.arrays.items()}
    for i, replica in enumerate(scored):
        for sol, fit in replica.items():
            arrays[array_name("fit", sol)][i] = fit
    return replace(results, name=variant.name, arrays=arrays, seconds=0.0)


def _refilter_replica(experiment, variant, stored, solutions, seed, name, rng, i):
    """Replica ``i`` of :func:`refilter`: its data simulated again, each stored filter scored as ``variant`` says."""
    model = experiment.model
    ny, nu = model.ny, model.nu
    tr, _ = experiment.simulate(rng)
    snr_y = snr(tr.x[experiment.n_id:] @ model.C.T, tr.v[experiment.n_id:])
    if np.all(np.isfinite(stored["snr_y"][i])) and not np.allclose(snr_y, stored["snr_y"][i], rtol=1e-12, atol=0):
        raise ValueError(f"replica {i}: the data simulated from seed {seed!r} are not those of the stored run "
                         f"{name!r} (SNR {snr_y} against {stored['snr_y'][i]}); pass the run's seed and experiment")
    u = tr.u if nu else None
    fits = {}
    for sol in solutions:
        theta = stored[sol][i]
        if np.all(np.isfinite(theta)):
            order = filter_order(experiment, sol)
            flt = SteadyStateFilter.from_theta(theta.reshape(order, order + ny + nu), ny, nu)
            fits[sol] = (_score(variant, flt, tr, u) if experiment.C2 is None
                         else score_z(variant, flt, tr, u, sol in STATE_SOLUTIONS))
    return fits
