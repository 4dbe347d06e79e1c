"""A notebook's parameters checked by name before its work starts: one checker, one message.

Each notebook declares what its parameters must be in the cell after its papermill
``parameters`` cell::

    from booktools import params
    params.check(globals(), {"seed": "seed", "n_mc": "count", "results_dir": "path?"})

so that plain papermill (``-p n_mc ten``) is refused with the parameter's name and what it
expects, before any work. ``./run book`` reads the same specification from that cell
(:func:`notebook_spec`) and refuses a bad ``-p`` value before any kernel starts.

Kinds
-----
``seed``
    an integer >= 0
``count``
    an integer >= 1 (``True`` and ``2.5`` are refused, not truncated)
``count0``
    an integer >= 0
``counts``
    a non-empty list of integers >= 1
``positive?``
    a finite number > 0, or ``None``
``path?``, ``address?``
    text, or ``None``
``one of A,B,...``
    one of the listed names
``some of A,B,...``
    a non-empty list of distinct names among the listed ones
``vectors``
    a non-empty mapping of names to non-empty lists of finite numbers
"""

from __future__ import annotations

import ast
import math
import numbers

__all__ = ["CHECK_TAG", "ParameterError", "check", "check_value", "notebook_spec"]

CHECK_TAG = "parameters-check"   # the cell that calls check(); also tagged remove-input (booktools.cells)


class ParameterError(ValueError):
    """A notebook parameter of the wrong type or out of range; the message names it."""


def _is_int(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _names(kind):
    return [n.strip() for n in kind.split(" of ", 1)[1].split(",") if n.strip()]


def check_value(name, value, kind):
    """``value`` of parameter ``name`` against ``kind`` (see the module's kinds); ParameterError if it fails."""
    def refuse(expected):
        raise ParameterError(f"parameter {name!r} must be {expected}; got {value!r} ({type(value).__name__})")

    if kind == "seed":
        if not _is_int(value) or value < 0:
            refuse("an integer >= 0 (a seed)")
    elif kind in ("count", "count0"):
        low = 1 if kind == "count" else 0
        if not _is_int(value) or value < low:
            refuse(f"an integer >= {low}")
    elif kind == "counts":
        if not isinstance(value, list | tuple) or not value or not all(_is_int(v) and v >= 1 for v in value):
            refuse("a non-empty list of integers >= 1")
    elif kind == "positive?":
        if value is not None and (not isinstance(value, numbers.Real) or isinstance(value, bool)
                                  or not math.isfinite(value) or value <= 0):
            refuse("a finite number > 0, or None")
    elif kind in ("path?", "address?"):
        if value is not None and not isinstance(value, str):
            refuse(f"{'a folder' if kind == 'path?' else 'a scheduler address'} as text, or None")
    elif kind.startswith("one of "):
        if value not in _names(kind):
            refuse(f"one of {_names(kind)}")
    elif kind.startswith("some of "):
        allowed = _names(kind)
        if (not isinstance(value, list | tuple) or not value or len(set(map(str, value))) != len(value)
                or not all(isinstance(v, str) and v in allowed for v in value)):
            refuse(f"a non-empty list of distinct names among {allowed}")
    elif kind == "vectors":
        ok = isinstance(value, dict) and value and all(
            isinstance(k, str) and isinstance(v, list | tuple) and v
            and all(isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x) for x in v)
            for k, v in value.items())
        if not ok:
            refuse("a non-empty mapping of names to lists of finite numbers")
    else:
        raise ValueError(f"unknown parameter kind {kind!r} for {name!r}")
    return value


def check(namespace, spec):
    """Check the parameters ``spec`` names (``{name: kind}``) in ``namespace`` (a notebook's ``globals()``).

    Raises
    ------
    ParameterError
        For the first parameter of the wrong type or out of range, naming it and what it expects.
    """
    for name, kind in spec.items():
        if name not in namespace:
            raise ParameterError(f"parameter {name!r} is not defined (the parameters cell declares it)")
        check_value(name, namespace[name], kind)


def notebook_spec(nb):
    """The ``{name: kind}`` that notebook ``nb`` (an nbformat node) checks in its check cell; ``{}`` if none."""
    for cell in nb.cells:
        if cell.cell_type == "code" and CHECK_TAG in cell.metadata.get("tags", []):
            for node in ast.walk(ast.parse(cell.source)):
                if (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "check"
                        and len(node.args) == 2):
                    return ast.literal_eval(node.args[1])
    return {}
