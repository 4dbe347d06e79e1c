"""Carry-forward: an answer recomputed from the student's own upstream answer, outside the student's kernel.

Where an exercise computes one answer from another (Exercise 2.3: the share of simulated
averages within 0.1 kg, from the number of readings ``n_needed``), a wrong upstream value
need not cost the downstream answer too. The downstream answer's specification names the
function here and the upstream answers it takes::

    "share_within": {"tol": 1e-9, "carry": {"function": "ex-2-3/share_within", "given": ["n_needed"]}}

The grader (:mod:`booktools.grading`) calls the function with the notebook's parameters and
the student's encoded upstream values (checked here: a value that is not what the function
takes returns None) and gives the downstream answer its credit when it matches that result.
"""

from __future__ import annotations

__all__ = ["CARRY_FUNCTIONS", "carried_reference"]


def _share_within(parameters, n_needed):
    """Exercise 2.3: the share of 2000 averages of ``n_needed`` readings, uniform on the student's
    own half-width ``w`` (from the seed, as the exercise draws it), within 0.1 kg of the truth."""
    import numpy as np

    if isinstance(n_needed, bool) or not isinstance(n_needed, (int, float)) or n_needed != int(n_needed):
        return None
    n = int(n_needed)
    if not 1 <= n <= 20_000:   # the simulation's size is the student's: bounded, so no answer can stall the grader
        return None
    seed = parameters.get("seed", 2022)
    w = round(float(np.random.default_rng([seed, 2, 30]).uniform(2.0, 8.0)), 1)
    trials = np.random.default_rng([seed, 2, 3]).uniform(-w, w, size=(2000, n)).mean(axis=1)
    return float(np.mean(np.abs(trials) <= 0.1))


CARRY_FUNCTIONS = {"ex-2-3/share_within": _share_within}
"""The carry-forward functions, by the name an answer's ``carry`` specification gives."""


def carried_reference(spec, parameters, student_values):
    """The downstream reference recomputed from the student's upstream answers, or None.

    ``spec``: the downstream answer's specification (with ``carry``); ``student_values``: the
    student's encoded answers of the exercise (``{name: value}``). None when the spec has no
    ``carry``, names an unknown function, or an upstream value is missing or unusable.

    Raises
    ------
    ValueError
        ``spec["carry"]`` names a function that :data:`CARRY_FUNCTIONS` does not hold.
    """
    carry = (spec or {}).get("carry")
    if not carry:
        return None
    fn = CARRY_FUNCTIONS.get(carry.get("function"))
    if fn is None:
        raise ValueError(f"carry function {carry.get('function')!r} is not one of {sorted(CARRY_FUNCTIONS)}")
    given = [student_values.get(name) for name in carry.get("given", [])]
    if any(v is None or isinstance(v, (dict, list)) for v in given):
        return None
    return fn(dict(parameters or {}), *given)
