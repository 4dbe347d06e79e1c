"""A Chapter 7 comparison described by a file: the study file (TOML) and its loader.

A study file describes a system, its desired variable, the noise of its measurement, the input,
the sizes, the solutions to compare, the seed and the number of replicas. :func:`load_study` reads
one into an :class:`~ddfilter_lite.comparison.experiments.Experiment` and the run's settings
(:class:`StudySettings`), every key checked, an error naming the key and what it expects. The
book's own experiments are study files too (``data/studies/E1.toml`` .. ``E6.toml``,
``aerospace.toml``): they load into the very experiments of
:func:`~ddfilter_lite.comparison.experiments.univariate_experiment` and
:func:`~ddfilter_lite.comparison.experiments.aerospace_experiment`, array for array.

The format (every matrix a list of rows; a number is accepted for a 1 x 1 matrix)::

    name = "two-state"              # names the stored results and the report
    description = "..."             # optional, shown in the report
    seed = 2027                     # an integer or a list of integers
    n_mc = 200                      # replicas
    solutions = ["Baseline", "Standard QR", "Standard QhatRhat", "Direct", "Direct ARX"]  # optional: all

    [system]
    A = [[0.9, 0.2], [0.0, 0.7]]
    B = [[1.0], [0.5]]              # optional: no input
    C = [[1.0, 0.0]]
    G = [[1.0, 0.0], [0.0, 1.0]]    # optional: the identity
    Q = [[0.1, 0.0], [0.0, 0.1]]    # covariance of w (see noise_values)
    R = [[0.2]]                     # covariance of v
    C2 = [[0.0, 1.0]]               # optional: z = C2 x; the whole state when absent
    Sigma_e = [[0.01]]              # covariance of the noise on the measured z (nz x nz)
    Sigma_x = [[0.01, 0.0], [0.0, 0.01]]  # optional: noise of the state measurement the standard
                                    # solutions identify from (needed for them when z is not the state)
    noise_values = "covariance"     # or "standard deviation": Q, R, Sigma_e, Sigma_x are then numbers or
                                    # lists of per-component standard deviations (diagonal covariances)
    initial = "stationary"          # the initial state: mean zero, stationary covariance

    [input]                         # optional: kind = "none"
    kind = "white"                  # "none", "white", "multisine" or "file"
    covariance = [[1.0]]            # white: u_k ~ N(0, covariance), drawn once (the same in every replica)
    seed = 1                        # white: the seed of that draw
    # multisine: n_sinusoids, band = [lo, hi] (fractions of Nyquist), amplitude, phase_seed
    # file: path = "u.csv" (relative to the study file; N_ID + N_VL rows, nu columns, comma-separated, or .npy)

    [sizes]
    N_ID = 1000
    N_VL = 1000

    [options]                       # optional: the book's defaults
    direct_barrier = true
    filter_start = "record"         # or "validation"
    snr_label = 10.0                # optional label
    source = "..."                  # optional: where the definition comes from (default: "study file <file name>",
                                    # not its folder, so a copy elsewhere reuses the same stored replicas)
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddfilter_lite.comparison.experiments import (
    FILTER_STARTS,
    SOLUTIONS,
    STANDARD_SOLUTIONS,
    Experiment,
    check_experiment_solutions,
    multisine,
)
from ddfilter_lite.foundations.models import LinearStateSpace, stationary_initial

__all__ = ["StudySettings", "StudyFileError", "load_study", "read_study", "studies_dir"]

_TOP = {"name", "description", "seed", "n_mc", "solutions", "system", "input", "sizes", "options"}
_SYSTEM = {"A", "B", "C", "G", "Q", "R", "C2", "Sigma_e", "Sigma_x", "noise_values", "initial"}
_INPUT = {"none": {"kind"}, "white": {"kind", "covariance", "seed"},
          "multisine": {"kind", "n_sinusoids", "band", "amplitude", "phase_seed"}, "file": {"kind", "path"}}
_SIZES = {"N_ID", "N_VL"}
_OPTIONS = {"direct_barrier", "filter_start", "snr_label", "source"}
NOISE_VALUES = ("covariance", "standard deviation")


class StudyFileError(ValueError):
    """A study file that cannot be read: the message names the file and the key.

    Examples
    --------
    >>> try:
    ...     load_study({"name": "x"})
    ... except StudyFileError as exc:
    ...     print(exc)
    study: n_mc is missing (a value)
    """


@dataclass(frozen=True)
class StudySettings:
    """A study read from its file: the experiment and how to run it.

    Attributes
    ----------
    experiment : Experiment
    seed : int or tuple of int
    n_mc : int
        Replicas.
    solutions : tuple of str
        The solutions to compare, in the thesis's order.
    description : str
    path : Path or None
        The file it was read from.

    Examples
    --------
    >>> s = load_study(studies_dir() / "example-two-state.toml")
    >>> s.name, s.seed, s.n_mc, s.experiment.nz
    ('example-two-state', 1, 200, 1)
    """

    experiment: Experiment
    seed: object
    n_mc: int
    solutions: tuple
    description: str = ""
    path: Path | None = None

    @property
    def name(self):
        return self.experiment.name


def studies_dir():
    """The folder of the book's study files, ``data/studies`` (beside the thesis data).

    Examples
    --------
    >>> sorted(p.stem for p in studies_dir().glob("E*.toml"))
    ['E1', 'E2', 'E3', 'E4', 'E5', 'E6']
    """
    from ddfilter_lite import thesis_data

    return thesis_data.data_dir() / "studies"


def read_study(path):
    """The parsed TOML of a study file (a dict), with errors naming the file.

    Raises
    ------
    FileNotFoundError
        When there is no such file.
    StudyFileError
        When it is not valid TOML.

    Examples
    --------
    >>> doc = read_study(studies_dir() / "E1.toml")
    >>> doc["name"], doc["system"]["noise_values"], doc["sizes"]["N_ID"]
    ('E1', 'standard deviation', 6000)
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no study file {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise StudyFileError(f"{path}: not a valid TOML file: {exc}") from None


def load_study(source, base=None):
    """An :class:`Experiment` and its run settings from a study file (a path) or its parsed contents (a dict).

    Parameters
    ----------
    source : path or dict
        The study file, or what :func:`read_study` returns.
    base : path, optional
        Folder of relative input files (default: the study file's folder).

    Returns
    -------
    StudySettings

    Raises
    ------
    StudyFileError
        Naming the file and the key (e.g. ``system.Q``) and what it expects: a missing or unknown key,
        a value of the wrong type or shape, a matrix that does not fit the system.

    Examples
    --------
    >>> study = load_study(studies_dir() / "E3.toml")
    >>> study.name, study.n_mc, study.experiment.n_id, study.solutions == SOLUTIONS
    ('E3', 1000, 6000, True)
    >>> load_study({"name": "x", "seed": 1, "n_mc": 5, "system": {}, "sizes": {"N_ID": 10, "N_VL": 10}})
    Traceback (most recent call last):
        ...
    ddfilter_lite.comparison.study_files.StudyFileError: study: system.A is missing (a matrix)
    """
    if isinstance(source, dict):
        doc, path, where = source, None, "study"
        base = Path(".") if base is None else Path(base)
    else:
        path = Path(source)
        doc, where = read_study(path), str(path)
        base = path.parent if base is None else Path(base)
    r = _Reader(where)
    r.keys(doc, _TOP, "", required={"name", "seed", "n_mc", "system", "sizes"})
    name = r.string(doc, "name")
    description = r.string(doc, "description", "") if "description" in doc else ""
    seed = r.seed(doc)
    n_mc = r.whole(doc, "n_mc", 1)
    system = r.table(doc, "system")
    r.keys(system, _SYSTEM, "system.", required={"A", "C", "Q", "R", "Sigma_e"})
    noise = system.get("noise_values", "covariance")
    if noise not in NOISE_VALUES:
        r.fail("system.noise_values", f"one of {NOISE_VALUES}", repr(noise))
    A = r.matrix(system, "A", "system.")
    nx = A.shape[0]
    if A.shape != (nx, nx):
        r.fail("system.A", "a square matrix", f"shape {A.shape}")
    C = r.matrix(system, "C", "system.", cols=nx)
    ny = C.shape[0]
    B = r.matrix(system, "B", "system.", rows=nx) if "B" in system else None
    G = r.matrix(system, "G", "system.", rows=nx) if "G" in system else None
    nw = nx if G is None else G.shape[1]
    C2 = r.matrix(system, "C2", "system.", cols=nx) if "C2" in system else None
    if C2 is not None and C2.shape == (nx, nx) and np.array_equal(C2, np.eye(nx)):
        C2 = None   # the identity: the whole state, as the thesis's experiments (and their computation)
    nz = nx if C2 is None else C2.shape[0]
    Q = r.noise(system, "Q", nw, noise)
    R = r.noise(system, "R", ny, noise)
    Sigma_e = r.noise(system, "Sigma_e", nz, noise)
    Sigma_x = r.noise(system, "Sigma_x", nx, noise) if "Sigma_x" in system else None
    initial = system.get("initial", "stationary")
    if initial != "stationary":
        r.fail("system.initial", "'stationary' (mean zero, the stationary covariance)", repr(initial))
    sizes = r.table(doc, "sizes")
    r.keys(sizes, _SIZES, "sizes.", required=_SIZES)
    n_id, n_vl = r.whole(sizes, "N_ID", 1, "sizes."), r.whole(sizes, "N_VL", 2, "sizes.")
    options = r.table(doc, "options") if "options" in doc else {}
    r.keys(options, _OPTIONS, "options.")
    barrier = options.get("direct_barrier", True)
    if not isinstance(barrier, bool):
        r.fail("options.direct_barrier", "true or false", repr(barrier))
    start = options.get("filter_start", "record")
    if start not in FILTER_STARTS:
        r.fail("options.filter_start", f"one of {FILTER_STARTS}", repr(start))
    label = options.get("snr_label")
    if label is not None and (isinstance(label, bool) or not isinstance(label, (int, float))):
        r.fail("options.snr_label", "a number", repr(label))
    src = r.string(options, "source", "options.") if "source" in options else (f"study file {path.name}" if path else "study file")
    try:
        core = LinearStateSpace(A, C, Q, R, G=G)
        P0 = stationary_initial(core).P0
        model = LinearStateSpace(A, C, Q, R, B=B, G=G, x0_mean=np.zeros(nx), P0=P0)
    except ValueError as exc:
        raise StudyFileError(f"{where}: system: {exc}") from None
    u = r.input(doc.get("input", {"kind": "none"}), model.nu, n_id + n_vl, base)
    try:
        experiment = Experiment(name, model, Sigma_e, n_id, n_vl, u=u,
                                snr_label=None if label is None else float(label), source=src,
                                direct_barrier=barrier, filter_start=start, C2=C2, Sigma_x=Sigma_x)
    except (TypeError, ValueError) as exc:
        raise StudyFileError(f"{where}: {exc}") from None
    if "solutions" in doc:
        sols = doc["solutions"]
        if not isinstance(sols, list) or not all(isinstance(s, str) for s in sols):
            r.fail("solutions", f"a list of names from {SOLUTIONS}", repr(sols))
        order = {s: i for i, s in enumerate(SOLUTIONS)}
        unknown = [s for s in sols if s not in order]
        if unknown:
            r.fail("solutions", f"names from {SOLUTIONS}", f"unknown {unknown}")
        sols = tuple(sorted(sols, key=order.__getitem__))
    else:
        sols = SOLUTIONS if experiment.measures_state else tuple(s for s in SOLUTIONS if s not in STANDARD_SOLUTIONS)
    try:
        sols = check_experiment_solutions(experiment, sols)
    except ValueError as exc:
        raise StudyFileError(f"{where}: solutions: {exc}") from None
    return StudySettings(experiment, seed, n_mc, sols, description, path)


class _Reader:
    """The checks of :func:`load_study`, each naming the file and the key."""

    def __init__(self, where):
        self.where = where

    def fail(self, key, expected, got):
        raise StudyFileError(f"{self.where}: {key}: expected {expected}; got {got}")

    def keys(self, table, known, prefix, required=()):
        unknown = sorted(set(table) - set(known))
        if unknown:
            raise StudyFileError(f"{self.where}: unknown key(s) {', '.join(prefix + k for k in unknown)}; "
                                 f"the keys{' of ' + prefix.rstrip('.') if prefix else ''} are {sorted(known)}")
        for k in sorted(required):
            if k not in table:
                what = "a table" if k in ("system", "sizes") else ("a matrix" if prefix == "system." else "a value")
                raise StudyFileError(f"{self.where}: {prefix}{k} is missing ({what})")

    def table(self, doc, key):
        value = doc[key]
        if not isinstance(value, dict):
            self.fail(key, "a table ([" + key + "])", type(value).__name__)
        return value

    def string(self, doc, key, prefix=""):
        value = doc[key]
        if not isinstance(value, str) or (key == "name" and not value):
            self.fail(prefix + key, "a non-empty string" if key == "name" else "a string", repr(value))
        return value

    def whole(self, doc, key, low, prefix=""):
        value = doc[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            self.fail(prefix + key, f"a whole number of at least {low}", repr(value))
        return value

    def seed(self, doc):
        value = doc["seed"]
        ok = (isinstance(value, int) and not isinstance(value, bool) and value >= 0) or (
            isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                                      for v in value))
        if not ok:
            self.fail("seed", "a non-negative integer or a list of them", repr(value))
        return value if isinstance(value, int) else tuple(value)

    def matrix(self, table, key, prefix, rows=None, cols=None):
        value = table[key]
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [[value]]
        ok = (isinstance(value, list) and value and all(isinstance(row, list) and row for row in value)
              and len({len(row) for row in value}) == 1
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for row in value for v in row))
        if not ok:
            self.fail(prefix + key, "a matrix: a list of rows of numbers, all of one length", repr(value)[:80])
        M = np.array(value, dtype=float)
        if not np.all(np.isfinite(M)):
            self.fail(prefix + key, "finite numbers", "nan or inf")
        if rows is not None and M.shape[0] != rows:
            self.fail(prefix + key, f"{rows} row(s) (one per state)", f"shape {M.shape}")
        if cols is not None and M.shape[1] != cols:
            self.fail(prefix + key, f"{cols} column(s) (one per state)", f"shape {M.shape}")
        return M

    def noise(self, table, key, size, noise):
        if noise == "covariance":
            M = self.matrix(table, key, "system.")
            if M.shape != (size, size):
                self.fail(f"system.{key}", f"a covariance matrix of shape ({size}, {size})", f"shape {M.shape}")
            return M
        value = table[key]   # standard deviations: one per component, squared
        values = value if isinstance(value, list) else [value]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0 for v in values):
            self.fail(f"system.{key}", "a standard deviation (a number >= 0) or a list of them, one per component "
                      "(noise_values = 'standard deviation')", repr(value)[:80])
        if len(values) != size:
            self.fail(f"system.{key}", f"{size} standard deviation(s)", f"{len(values)}")
        if size == 1:
            return np.array([[values[0] ** 2]])   # the squaring of univariate_experiment, bit for bit
        return np.diag([v ** 2 for v in values])

    def input(self, spec, nu, n, base):
        if not isinstance(spec, dict):
            self.fail("input", "a table ([input])", type(spec).__name__)
        kind = spec.get("kind", "none")
        if kind not in _INPUT:
            self.fail("input.kind", f"one of {tuple(_INPUT)}", repr(kind))
        unknown = sorted(set(spec) - _INPUT[kind])
        if unknown:
            raise StudyFileError(f"{self.where}: unknown key(s) {', '.join('input.' + k for k in unknown)} for "
                                 f"input.kind = {kind!r}; its keys are {sorted(_INPUT[kind])}")
        if kind == "none":
            if nu:
                self.fail("input.kind", f"an input for the {nu} column(s) of system.B", "'none'")
            return None
        if not nu:
            self.fail("input.kind", "'none': the system has no B", repr(kind))
        missing = sorted(_INPUT[kind] - set(spec) - ({"seed"} if kind == "white" else set()))
        if missing:
            raise StudyFileError(f"{self.where}: input.{missing[0]} is missing (input.kind = {kind!r})")
        if kind == "white":
            cov = self.matrix(spec, "covariance", "input.")
            if cov.shape != (nu, nu):
                self.fail("input.covariance", f"a covariance matrix of shape ({nu}, {nu})", f"shape {cov.shape}")
            seed = spec.get("seed", 0)
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                self.fail("input.seed", "a non-negative integer", repr(seed))
            try:
                return np.random.default_rng(seed).multivariate_normal(np.zeros(nu), cov, size=n, method="cholesky")
            except np.linalg.LinAlgError:
                self.fail("input.covariance", "a positive definite covariance", "a singular or indefinite matrix")
        if kind == "multisine":
            if nu != 1:
                self.fail("input.kind", "'multisine' only for one input (system.B with one column)", f"{nu} inputs")
            band = spec["band"]
            if not (isinstance(band, list) and len(band) == 2):
                self.fail("input.band", "[lo, hi], fractions of the Nyquist frequency", repr(band))
            try:
                return multisine(n, spec["n_sinusoids"], tuple(band), spec["amplitude"], spec["phase_seed"])
            except (TypeError, ValueError) as exc:
                raise StudyFileError(f"{self.where}: input: {exc}") from None
        p = Path(spec["path"])
        p = p if p.is_absolute() else base / p
        if not p.is_file():
            self.fail("input.path", "an existing file (relative to the study file)", str(p))
        try:
            u = np.load(p) if p.suffix == ".npy" else np.loadtxt(p, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise StudyFileError(f"{self.where}: input.path: {p} is not a numeric CSV or .npy file: {exc}") from None
        u = np.asarray(u, dtype=float).reshape(len(u), -1)
        if u.shape != (n, nu):
            self.fail("input.path", f"an input of shape (N_ID + N_VL, nu) = ({n}, {nu})", f"shape {u.shape} in {p}")
        return u
