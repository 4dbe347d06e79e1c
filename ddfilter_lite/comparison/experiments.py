"""The experiments of thesis Chapter 7 and one Monte-Carlo replica of them.

An :class:`Experiment` holds the true system, the noise of the desired-variable
measurement, the sizes of the identification and validation sets and the input. Its
definitions come from ``data/ch07_univariate.json`` (Section 7.1, Table 7.1; the printed
noise values are standard deviations, see the errata) and ``data/ch07_aerospace.json``
(Section 7.2, Eqs. 7.21-7.23; covariance matrices).

:func:`run_replica` is one replica of Section 7.1.2: simulate ``N = N_ID + N_VL`` samples,
fit every solution of Section 7.1.3 on the identification set, run each filter over the
outputs and score it on the validation set with the NRMSE fit (7.20) against the true
state (the "ground truth" the thesis scores against). Every solution ends as a
:class:`~ddfilter_lite.foundations.kalman.SteadyStateFilter` (Eq. 7.7), so one function applies and
scores them all. A solution that fails (a solver error, a DARE without a stabilizing
solution, an unstable filter) is recorded as failed with its reason; the others go on.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from ddfilter_lite import _checks, thesis_data
from ddfilter_lite.comparison.metrics import filter_fit, snr
from ddfilter_lite.comparison.solutions import REGISTRY, ReplicaData
from ddfilter_lite.engine.results import array_name
from ddfilter_lite.engine.runner import map_replicas
from ddfilter_lite.foundations.kalman import SteadyStateFilter, steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, stationary_initial
from ddfilter_lite.standard.datasets import simulate_identification
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["SOLUTIONS", "Experiment", "univariate_experiment", "aerospace_experiment", "multisine",
           "run_replica", "replica_layout", "array_name", "refilter", "FILTER_STARTS", "check_solutions",
           "ExperimentReplica"]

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
    """One experiment of Chapter 7.

    Two settings are the book's choices, not the thesis's, and can be changed with
    :meth:`variant`: ``direct_barrier`` (the OE fit of the Direct solution keeps its filter
    stable with the barrier of :func:`~ddfilter_lite.direct.fits.fit_oe`; the thesis's fit has
    none) and ``filter_start`` (one of :data:`FILTER_STARTS`).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> experiment.n, experiment.variant(direct_barrier=False).name
    (600, 'demo[no barrier]')
    >>> tr, z = experiment.simulate(np.random.default_rng(0))
    >>> tr.x.shape, z.shape
    ((600, 1), (300, 1))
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

    def __post_init__(self):
        if self.filter_start not in FILTER_STARTS:
            raise ValueError(f"filter_start must be one of {FILTER_STARTS}; got {self.filter_start!r}")
        if not isinstance(self.direct_barrier, (bool, np.bool_)):
            raise ValueError(f"direct_barrier must be True or False; got {self.direct_barrier!r}")

    @property
    def n(self):
        return self.n_id + self.n_vl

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
        the identification set (``N_ID`` samples) and the trajectory of all ``N`` samples."""
        return simulate_identification(self.model, self.n, self.Sigma_e, rng, u=self.u, n_id=self.n_id)

    def simulate(self, rng):
        """One realization: trajectory of ``N`` samples and the desired variable on the identification set."""
        data, tr = self.identification(rng)
        return tr, data.z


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
    return Experiment(label, model, np.array([[e["Sigma_e"] ** 2]]), size, int(table["N_VL"]),
                      snr_label=float(e["SNR"]), source="Table 7.1 (values read as standard deviations)")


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
    nx, ny, nu = experiment.model.nx, experiment.model.ny, experiment.model.nu
    n_theta = nx * (nx + ny + nu)
    layout = {"snr_y": (ny,), "snr_z": (nx,), "A": (nx, nx), "C": (ny, nx), "Q": (nx, nx), "R": (ny, ny)}
    for sol in SOLUTIONS:
        layout[array_name("fit", sol)] = (nx,)
        layout[array_name("theta", sol)] = (n_theta,)
    layout["optimality_Direct"] = ()  # relative offset of the OE fit (DirectFit.optimality)
    layout["gradient_Direct"] = ()  # its gradient norm (DirectFit.gradient_norm)
    layout["nfev_Direct"] = ()  # its residual evaluations
    return layout


def run_replica(experiment, rng, baseline=None, solutions=SOLUTIONS, als_lags=15):
    """One Monte-Carlo replica: simulate, fit each solution, filter, score (Sections 7.1.2-7.1.7).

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
    solutions = check_solutions(solutions)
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
    for name, solution in REGISTRY.items():   # the thesis's order; one scoring for every filter
        if name not in solutions:
            continue
        try:
            flt = solution(replica).require_stable()
            values[array_name("theta", name)] = flt.theta.ravel()
            values[array_name("fit", name)] = _score(experiment, flt, tr, u)
        except Exception as exc:  # recorded, never silent, never fatal to the other solutions
            failures[name] = f"{type(exc).__name__}: {exc}"
    return values, failures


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
        self.experiment, self.solutions = experiment, check_solutions(solutions)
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
                "input": None if e.u is None else f"{np.shape(e.u)} samples"}

    def definition_bytes(self):
        """The experiment's arrays, bytes for bytes (the fingerprint's exact part)."""
        e, m = self.experiment, self.experiment.model
        parts = [np.ascontiguousarray(a).tobytes() for a in (m.A, m.B, m.C, m.Q, m.R, e.Sigma_e)]
        if e.u is not None:
            parts.append(np.ascontiguousarray(e.u).tobytes())
        return b"".join(parts)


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
        Processes (joblib's loky backend); the result is the same for any count.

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
    nx, ny, nu = model.nx, model.ny, model.nu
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
            fits[sol] = _score(variant, SteadyStateFilter.from_theta(theta.reshape(nx, nx + ny + nu), ny, nu), tr, u)
    return fits
