"""How stable a verdict is: the share of bootstrap resamples of its replicas that give the same verdict.

A verdict on Monte-Carlo evidence rests on a finite set of replicas; another seed draws other replicas. Rather
than rerun the fits, the per-replica numbers the rule uses are resampled with replacement
(:data:`~ddfilter_lite.claims.records.N_RESAMPLES` times), the rule's evidence is recomputed from each resample,
and the verdict is judged again. The share of resamples that give the original verdict is the verdict's
stability; below :data:`~ddfilter_lite.claims.records.STABLE_SHARE` the ledger flags it.

:class:`Replicas` carries the numbers (in groups: the arrays of one group are rows of the same replicas and are
resampled together, so paired differences stay paired; groups, e.g. experiments, are resampled independently)
and the function that turns them into the rule's evidence.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ddfilter_lite.claims.records import N_RESAMPLES, ClaimError

__all__ = ["Replicas", "ResampledGroup", "resample", "resampled_verdicts", "stability_share", "resample_entropy"]


@dataclass(frozen=True)
class Replicas:
    """The per-replica numbers a verdict rests on, and how to make the rule's evidence of them.

    Parameters
    ----------
    samples : mapping str -> mapping str -> array_like
        Groups of arrays with one row per replica (axis 0). The arrays of one group must have the same number of
        rows: they are resampled with the same indices.
    evidence : callable
        ``evidence(samples)`` -> the judge's evidence (a dict of the rule's arguments), for ``samples`` of the
        same shape as above.
    seed : int, sequence of int or None
        The seed of the run the replicas come from (recorded with the verdict).

    Examples
    --------
    >>> import numpy as np
    >>> r = Replicas({"E1": {"d": np.arange(10.0)}}, lambda s: {"value": float(np.mean(s["E1"]["d"]))}, seed=7)
    >>> r.counts(), r.evidence(r.arrays())
    ({'E1': 10}, {'value': 4.5})
    """

    samples: Mapping
    evidence: Callable
    seed: object = None

    def arrays(self):
        """The samples as numpy arrays, checked: group -> name -> array, equal rows within a group."""
        if not isinstance(self.samples, Mapping) or not self.samples:
            raise ClaimError(f"Replicas.samples must be a non-empty mapping group -> mapping name -> array; "
                             f"got {type(self.samples).__name__}")
        out = {}
        for g, arrays in self.samples.items():
            if not isinstance(arrays, Mapping) or not arrays:
                raise ClaimError(f"Replicas.samples[{g!r}] must be a non-empty mapping name -> array")
            group = {k: np.asarray(v) for k, v in arrays.items()}
            rows = {k: (a.shape[0] if a.ndim else None) for k, a in group.items()}
            if None in rows.values() or len(set(rows.values())) != 1:
                raise ClaimError(f"the arrays of Replicas.samples[{g!r}] must have one row per replica, the same "
                                 f"number each; got rows {rows}")
            out[str(g)] = group
        return out

    def counts(self):
        """The number of replicas of each group."""
        return {g: int(next(iter(a.values())).shape[0]) for g, a in self.arrays().items()}


def resample_entropy(seed, label):
    """Integers for :class:`numpy.random.SeedSequence` from a run's ``seed`` (None, an int, or a sequence or a
    mapping of them: the seeds of several studies) and a ``label`` (the claim's id), so each claim's resamples are
    fixed by the run and differ between claims.

    Examples
    --------
    >>> resample_entropy([2022, 6], "a") == resample_entropy([2022, 6], "a"), resample_entropy(1, "a") != resample_entropy(1, "b")
    (True, True)
    >>> resample_entropy({"univariate": 2022, "multivariate": [2022, 7]}, "a")[:3]
    [2022, 7, 2022]
    """
    def flat(x):
        if x is None:
            return []
        if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
            return [int(x)]
        if isinstance(x, Mapping):
            return [i for k in sorted(x, key=str) for i in flat(x[k])]
        if isinstance(x, (list, tuple)):
            return [i for v in x for i in flat(v)]
        raise ClaimError(f"seed must be None, an int, or a sequence or mapping of them; got {seed!r}")

    ints = flat(seed)
    if any(i < 0 for i in ints):
        raise ClaimError(f"seed must be non-negative; got {seed!r}")
    return [*ints, zlib.crc32(str(label).encode())]


class ResampledGroup(Mapping):
    """The arrays of one group of a bootstrap resample: ``group[k][rows]``, each made when first read.

    A rule's evidence usually reads a few of a group's arrays (the fits of one experiment, say) out of many
    (every estimate, every failure message); indexing only those keeps a resample's cost to what the rule
    uses. The values are the same as indexing every array at once.

    Examples
    --------
    >>> import numpy as np
    >>> g = ResampledGroup({"a": np.arange(5), "b": np.arange(5) * 10}, np.array([4, 4, 0]))
    >>> g["b"].tolist(), len(g), sorted(g), g.read()
    ([40, 40, 0], 2, ['a', 'b'], ['b'])
    """

    def __init__(self, group, rows):
        self._group, self._rows, self._made = group, rows, {}

    def __getitem__(self, key):
        if key not in self._made:
            self._made[key] = self._group[key][self._rows]
        return self._made[key]

    def __iter__(self):
        return iter(self._group)

    def __len__(self):
        return len(self._group)

    def read(self):
        """The names of the arrays made so far."""
        return sorted(self._made)


def resample(arrays, rng):
    """One bootstrap resample of checked ``arrays`` (see :meth:`Replicas.arrays`): per group, rows drawn with
    replacement, the same rows for every array of the group (each array indexed when first read:
    :class:`ResampledGroup`).

    Examples
    --------
    >>> import numpy as np
    >>> out = resample({"g": {"a": np.arange(5), "b": np.arange(5) * 10}}, np.random.default_rng(0))
    >>> bool(np.all(out["g"]["b"] == out["g"]["a"] * 10))
    True
    """
    out = {}
    for g, group in arrays.items():
        n = next(iter(group.values())).shape[0]
        out[g] = ResampledGroup(group, rng.integers(0, n, size=n))
    return out


def resampled_verdicts(decide, replicas, label, n_resamples=N_RESAMPLES):
    """The verdicts ``decide(evidence)`` gives on ``n_resamples`` bootstrap resamples of ``replicas``.

    A resample on which the evidence cannot be computed (too few finite replicas) counts as the verdict
    ``"no evidence"``.

    Examples
    --------
    >>> import numpy as np
    >>> r = Replicas({"g": {"d": np.r_[np.ones(50), -np.ones(50)]}}, lambda s: {"m": float(np.mean(s["g"]["d"]))})
    >>> v = resampled_verdicts(lambda e: "up" if e["m"] > 0 else "down", r, "demo", 100)
    >>> len(v), sorted(set(v))
    (100, ['down', 'up'])
    """
    if int(n_resamples) < 1:
        raise ClaimError(f"n_resamples must be at least 1; got {n_resamples}")
    arrays = replicas.arrays()
    rng = np.random.default_rng(np.random.SeedSequence(resample_entropy(replicas.seed, label)))
    out = []
    for _ in range(int(n_resamples)):
        try:
            out.append(decide(replicas.evidence(resample(arrays, rng))))
        except (ClaimError, ValueError):
            out.append("no evidence")
    return out


def stability_share(verdict, verdicts):
    """The share of ``verdicts`` equal to ``verdict``.

    Examples
    --------
    >>> stability_share("refuted", ["refuted", "partly", "refuted", "refuted"])
    0.75
    """
    if not verdicts:
        raise ClaimError("stability_share needs at least one resampled verdict")
    return sum(v == verdict for v in verdicts) / len(verdicts)
