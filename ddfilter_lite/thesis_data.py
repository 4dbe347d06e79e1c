"""Reference values transcribed from the thesis, shipped as JSON files in ``data/``.

Each file names its source (section, algorithm, table, page). The folder is found next
to the package (the repository layout); set ``DDFILTER_DATA_DIR`` to read it elsewhere.
"""

from __future__ import annotations

import copy
import json
import os
from functools import cache
from pathlib import Path

__all__ = ["data_dir", "load"]


def data_dir():
    """The folder holding the thesis data files."""
    env = os.environ.get("DDFILTER_DATA_DIR")
    path = Path(env) if env else Path(__file__).resolve().parents[1] / "data"
    if not path.is_dir():
        raise FileNotFoundError(
            f"thesis data folder {path} not found: run from the repository checkout or set DDFILTER_DATA_DIR"
        )
    return path


@cache
def _load(path):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def load(name):
    """Load ``data/<name>.json`` (e.g. ``load("ch02_weights")``) as a dict.

    Raises
    ------
    FileNotFoundError
        Naming the missing file and the files that exist.
    """
    path = data_dir() / f"{name}.json"
    if not path.is_file():
        known = sorted(p.stem for p in data_dir().glob("*.json"))
        raise FileNotFoundError(f"no thesis data file {path.name!r}; available: {known}")
    return copy.deepcopy(_load(str(path)))  # callers may modify their copy
