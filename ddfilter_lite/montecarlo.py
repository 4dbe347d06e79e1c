"""Seeded Monte-Carlo replicas with failure accounting.

Every replica ``i`` draws from its own generator, spawned from one
:class:`numpy.random.SeedSequence`: replica ``i`` gets the same numbers however many
replicas run and in whatever order, so results do not depend on how the work is split.
A replica that raises is counted and reported with its error, never dropped silently, and
never stops the others.

(Parallel execution and resumable storage for the Chapter 7 comparisons build on this.)
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["replica_rngs", "ReplicaRun", "run_replicas"]


def replica_rngs(seed, n):
    """``n`` independent generators for replicas ``0..n-1`` of a run seeded by ``seed``."""
    n = int(n)
    if n < 1:
        raise ValueError(f"the number of replicas must be at least 1; got {n}")
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


@dataclass
class ReplicaRun:
    """Results of :func:`run_replicas`: ``results[i]`` is ``None`` where replica ``i`` failed."""

    results: list
    failures: list = field(default_factory=list)  # (index, "ExceptionType: message")
    seconds: float = 0.0

    @property
    def n_failed(self):
        return len(self.failures)

    @property
    def ok(self):
        """The results of the replicas that succeeded, in replica order."""
        return [r for r in self.results if r is not None]

    def summary(self):
        text = f"{len(self.results) - self.n_failed} of {len(self.results)} replicas succeeded in {self.seconds:.1f} s"
        if self.failures:
            kinds = {}
            for _, err in self.failures:
                kinds[err.split(":")[0]] = kinds.get(err.split(":")[0], 0) + 1
            text += f"; {self.n_failed} failed (" + ", ".join(f"{k}: {v}" for k, v in kinds.items()) + ")"
        return text


def run_replicas(fn, n, seed, label="replicas", progress=True):
    """Run ``fn(rng, i)`` for replicas ``i = 0..n-1``, each with its own seeded generator.

    Parameters
    ----------
    fn : callable
        ``fn(rng, i) -> result``; an exception marks the replica as failed.
    n : int
    seed : int
    label : str
        Shown in the progress line.
    progress : bool, default True
        Print one progress line to stdout at about every 10 % (not stderr: the book treats
        stderr as a warning).
    """
    rngs = replica_rngs(seed, n)
    results, failures = [None] * n, []
    start = time.perf_counter()
    step = max(1, n // 10)
    for i, rng in enumerate(rngs):
        try:
            results[i] = fn(rng, i)
        except Exception as exc:  # counted and reported, never silent
            failures.append((i, f"{type(exc).__name__}: {exc}"))
        if progress and ((i + 1) % step == 0 or i + 1 == n):
            print(f"{label}: {i + 1}/{n} done, {len(failures)} failed", file=sys.stdout, flush=True)
    return ReplicaRun(results, failures, time.perf_counter() - start)
