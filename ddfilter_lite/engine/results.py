"""The one results type of a Monte-Carlo run: arrays by replica, failures with their type and message.

:class:`Results` is what every stored run returns (the Chapter 7 experiments through
:func:`~ddfilter_lite.comparison.montecarlo.run_experiment`, the studies through
:func:`~ddfilter_lite.comparison.studies.run_study`). ``arrays[key]`` has the replicas on axis
0, NaN where a replica failed. A run with named ``solutions`` (Chapter 7's) keeps a failure
per replica and solution (``failed[:, j]``, ``messages[:, j]``); a run without (a study) keeps
one per replica.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Results", "array_name"]


def array_name(kind, solution):
    """Name of a stored per-solution array: ``array_name("fit", "Standard QR")`` is ``"fit_Standard_QR"``.

    ``kind`` is ``"fit"`` (NRMSE fit per state) or ``"theta"`` (the filter's parameters, flattened).
    The one place that names them: the replica layout, the replica and the stored results use it.

    Examples
    --------
    >>> array_name("fit", "Standard QR"), array_name("theta", "Direct ARX")
    ('fit_Standard_QR', 'theta_Direct_ARX')
    """
    if kind not in ("fit", "theta"):
        raise ValueError(f"kind must be 'fit' or 'theta'; got {kind!r}")
    return f"{kind}_{solution.replace(' ', '_')}"


def _reason(message):
    return str(message).split(":")[0]  # the exception type: stored as "ErrorType: message"


@dataclass
class Results:
    """All replicas of one run.

    Attributes
    ----------
    name : str
        The run's name (an experiment's, e.g. ``"E1"``, or a study's); also ``experiment``.
    solutions : tuple of str
        The named solutions of a Chapter 7 run; empty for a study.
    arrays : dict of str to ndarray
        Replicas on axis 0; also ``results[key]``.
    failed : ndarray of bool
        ``(n, len(solutions))`` with solutions, else ``(n,)``.
    messages : ndarray of str
        ``"ExceptionType: message"`` (at most 300 characters) where ``failed``, else ``""``.
    seconds : float
        Time this call spent computing (stored blocks cost nothing).
    n_stored : int
        Replicas found stored and verified, not computed by this call.

    Examples
    --------
    >>> import numpy as np
    >>> failed = np.array([[False, False], [False, True]])
    >>> messages = np.array([["", ""], ["", "UnstableFilterError: spectral radius 1.2"]])
    >>> res = Results("demo", ("Baseline", "Direct"), {"fit_Baseline": np.ones((2, 1)),
    ...               "fit_Direct": np.array([[0.5], [np.nan]])}, failed, messages)
    >>> res.n, res.n_failed, res.fit("Direct").shape, res.failure_counts()
    (2, 1, (2, 1), {'Baseline': {}, 'Direct': {'UnstableFilterError': 1}})
    >>> study = Results("study", (), {"x": np.array([1.0, np.nan])}, np.array([False, True]),
    ...                 np.array(["", "ValueError: no"]))
    >>> study.n_failed, study.failure_counts(), float(study["x"][0])
    (1, {'ValueError': 1}, 1.0)
    """

    name: str
    solutions: tuple
    arrays: dict
    failed: np.ndarray
    messages: np.ndarray
    seconds: float = 0.0
    n_stored: int = 0

    @property
    def experiment(self):
        """The run's name (the experiment's, for a Chapter 7 run)."""
        return self.name

    @property
    def n(self):
        """Number of replicas."""
        return self.failed.shape[0]

    @property
    def n_failed(self):
        """Replicas with a failure (of any solution)."""
        return int(np.asarray(self.failed).reshape(self.n, -1).any(axis=1).sum())

    def __getitem__(self, key):
        return self.arrays[key]

    def fit(self, solution):
        """NRMSE fits of one solution, shape (n_replicas, nz); NaN where it failed."""
        return self.arrays[array_name("fit", solution)]

    def theta(self, solution):
        """The filter parameters of one solution, flattened, per replica; NaN where it failed."""
        return self.arrays[array_name("theta", solution)]

    def failure_counts(self):
        """Failures by reason (the exception type, e.g. ``UnstableFilterError``): ``{reason: count}`` for a
        study, ``{solution: {reason: count}}`` with solutions."""
        if not self.solutions:
            out = {}
            for msg in self.messages[self.failed]:
                out[_reason(msg)] = out.get(_reason(msg), 0) + 1
            return out
        out = {}
        for j, sol in enumerate(self.solutions):
            reasons = {}
            for msg in self.messages[self.failed[:, j], j]:
                reasons[_reason(msg)] = reasons.get(_reason(msg), 0) + 1
            out[sol] = reasons
        return out
