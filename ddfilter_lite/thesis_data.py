"""Reference values transcribed from the thesis, shipped as JSON files in ``data/``.

Each file names its source (section, algorithm, table, page). The folder is, in order:
``$DDFILTER_DATA_DIR`` when set; ``ddfilter_lite/data`` inside an installed wheel (the wheel
carries a copy of the repository's ``data/``); ``data/`` next to the package in a checkout.
"""

from __future__ import annotations

import copy
import json
import os
from functools import cache
from pathlib import Path

__all__ = ["data_dir", "load"]


def data_dir():
    """The folder holding the thesis data files, as a :class:`pathlib.Path`.

    Raises
    ------
    FileNotFoundError
        When ``$DDFILTER_DATA_DIR`` names no folder, or no data folder is found.

    Examples
    --------
    >>> sorted(p.name for p in data_dir().glob("ch07_*.json"))
    ['ch07_aerospace.json', 'ch07_univariate.json']
    """
    env = os.environ.get("DDFILTER_DATA_DIR")
    if env:
        path = Path(env)
        if not path.is_dir():
            raise FileNotFoundError(f"DDFILTER_DATA_DIR names {path}, which is not a folder")
        return path
    here = Path(__file__).resolve().parent
    for path in (here / "data", here.parent / "data"):   # installed wheel, then repository checkout
        if path.is_dir() and any(path.glob("*.json")):
            return path
    raise FileNotFoundError(
        f"thesis data not found in {here / 'data'} (installed wheel) or {here.parent / 'data'} (checkout): "
        "install the ddfilter_lite wheel, run from the repository, or set DDFILTER_DATA_DIR")


@cache
def _load(path):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def load(name):
    """Load ``data/<name>.json`` (e.g. ``load("ch02_weights")``) as a dict.

    Returns
    -------
    dict
        A deep copy: the caller may modify it.

    Raises
    ------
    FileNotFoundError
        Naming the missing file and the files that exist.

    Examples
    --------
    >>> table = load("ch07_univariate")
    >>> isinstance(table, dict), "system" in table
    (True, True)
    >>> table["system"] = None  # a deep copy: the next load is unchanged
    >>> load("ch07_univariate")["system"] is None
    False
    >>> load("no_such_file")
    Traceback (most recent call last):
        ...
    FileNotFoundError: no thesis data file 'no_such_file.json'; available: [...]
    """
    path = data_dir() / f"{name}.json"
    if not path.is_file():
        known = sorted(p.stem for p in data_dir().glob("*.json"))
        raise FileNotFoundError(f"no thesis data file {path.name!r}; available: {known}")
    return copy.deepcopy(_load(str(path)))  # callers may modify their copy
