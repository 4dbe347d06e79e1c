"""Seeds of a Monte-Carlo run: one normal form, and one generator per replica index.

Replica ``i`` of a run seeded by ``seed`` draws from child ``i`` of
``numpy.random.SeedSequence(seed)`` (``spawn_key = (i,)``), so its numbers depend on its index
alone, never on how many replicas run, in which blocks, on which worker or in which order.
:func:`seed_entropy` gives every spelling of one seed one normal form (an int and its
one-element list are one seed; ``np.int64(1)``, ``[1]`` and ``(1,)`` are ``1``), which is what
enters a stored run's fingerprint; ``seed=None`` (fresh entropy at every call) is refused,
because a stored run must be reproducible from its seed.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["seed_entropy", "replica_seed"]


def seed_entropy(seed, name="seed"):
    """The normal form of a run's seed: an int, or a tuple of two or more non-negative ints.

    Parameters
    ----------
    seed : int or sequence of int
        What ``numpy.random.SeedSequence`` accepts as entropy, except ``None``.
    name : str
        The caller's argument name, for the error message.

    Returns
    -------
    int or tuple of int
        One entry: the int itself, so ``1``, ``np.int64(1)``, ``[1]`` and ``(1,)`` are one seed
        (``SeedSequence`` gives them the same streams).

    Raises
    ------
    ValueError
        For ``None`` (fresh entropy cannot be stored and reproduced), an empty sequence or a
        negative entry.
    TypeError
        For anything that is not an integer or a flat sequence of integers (a float, a bool, a
        string, a nested list).

    Examples
    --------
    >>> import numpy as np
    >>> seed_entropy(1), seed_entropy(np.int64(1)), seed_entropy([1]), seed_entropy((1,))
    (1, 1, 1, 1)
    >>> seed_entropy([2022, 7])
    (2022, 7)
    >>> seed_entropy(None)
    Traceback (most recent call last):
        ...
    ValueError: seed must be an int or a sequence of ints; None (fresh entropy at every call) cannot be reproduced
    """
    if seed is None:
        raise ValueError(f"{name} must be an int or a sequence of ints; None (fresh entropy at every call) "
                         "cannot be reproduced")
    items = list(seed) if isinstance(seed, (list, tuple, np.ndarray)) else [seed]
    if not items:
        raise ValueError(f"{name} must not be empty; got {seed!r}")
    out = []
    for item in items:
        if isinstance(item, (bool, np.bool_)) or not isinstance(item, numbers.Integral):
            raise TypeError(f"{name} must be an int or a flat sequence of ints; got {seed!r}")
        if int(item) < 0:
            raise ValueError(f"{name} must have non-negative entries; got {seed!r}")
        out.append(int(item))
    return out[0] if len(out) == 1 else tuple(out)


def replica_seed(entropy, index):
    """The ``SeedSequence`` of replica ``index``: child ``index`` of ``SeedSequence(entropy)``.

    The same object ``SeedSequence(entropy).spawn(n)[index]`` is, for any ``n > index``.

    Examples
    --------
    >>> import numpy as np
    >>> a = replica_seed((4, 2), 5)
    >>> b = np.random.SeedSequence([4, 2]).spawn(6)[5]
    >>> bool(np.array_equal(a.generate_state(4), b.generate_state(4)))
    True
    """
    entropy = seed_entropy(entropy)
    return np.random.SeedSequence(list(entropy) if isinstance(entropy, tuple) else entropy, spawn_key=(int(index),))

