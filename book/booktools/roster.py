"""A class: who the students are, which seed each was given, and whose notebook a submitted file is.

A roster is a CSV file with a header and one row per student::

    id,name,email,seed
    ana,Ana Lima,ana@example.org,
    dan,Dan Berg,,4711

``id`` (letters, digits, ``.``, ``-``; no ``_``: it separates the id from the notebook's name
in a flat folder of submissions) and ``name`` are required; ``email`` and ``seed`` are
optional. A student without a seed gets one drawn from the class seed
(:func:`student_seed`: a hash of the class seed and the id, so adding a student changes
nobody else's seed). ``./run export --roster class.csv`` writes the resolved roster (with
every seed) as ``roster.json`` beside the students' folders; ``./run grade --roster`` takes
either file and grades every submission against the seed the roster gives its student,
whatever the notebook's metadata claims.
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = ["Student", "Roster", "student_seed", "read_roster", "write_roster", "submission_owner"]

_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9.-]*")


@dataclass(frozen=True)
class Student:
    """One row of a roster."""

    id: str
    name: str
    email: str = ""
    seed: int = 0


@dataclass
class Roster:
    """The students of a class (in the roster's order), the class seed and the assigned notebooks."""

    students: list
    class_seed: int | None = None
    notebooks: list | None = None   # the stems exported for the class (None: any)
    parameters: dict | None = None  # the class's parameters besides the seed (None: the notebooks' own)

    def by_id(self):
        return {s.id: s for s in self.students}


def student_seed(class_seed, student_id):
    """The seed of student ``student_id`` in a class seeded ``class_seed``: an integer in [1000, 2**31)."""
    h = hashlib.sha256(f"ddfilter-class:{int(class_seed)}:{student_id}".encode()).digest()
    return 1000 + int.from_bytes(h[:8], "big") % (2**31 - 1000)


def read_roster(path, class_seed=None):
    """The :class:`Roster` of CSV (or ``roster.json``) file ``path``.

    Raises
    ------
    ValueError
        A missing column, an empty or malformed id, a repeated id or seed, a seed that is not
        an integer, or a student without a seed and no ``class_seed`` to draw one from; the
        message names the file and the row.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"roster={str(path)!r} is not a file (expected a CSV with columns id,name[,email][,seed])")
    if path.suffix == ".json":
        data = json.loads(path.read_text())
        rows, class_seed = data["students"], data.get("class_seed", class_seed)
        notebooks, parameters = data.get("notebooks"), data.get("parameters")
    else:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            fields = [c.strip().lower() for c in (reader.fieldnames or [])]
            missing = [c for c in ("id", "name") if c not in fields]
            if missing:
                raise ValueError(f"roster {path}: missing column(s) {missing}; the header must name id,name[,email][,seed]")
            rows = [{k.strip().lower(): (v or "").strip() for k, v in row.items() if k} for row in reader]
        notebooks = parameters = None
    students, seeds = [], {}
    for n, row in enumerate(rows, 2):
        sid = str(row.get("id", "")).strip()
        if not _ID.fullmatch(sid):
            raise ValueError(f"roster {path}, row {n}: id {sid!r} must be letters, digits, '.' or '-' "
                             f"(no '_', no spaces), starting with a letter or digit")
        seed = row.get("seed")
        if seed in (None, ""):
            if class_seed is None:
                raise ValueError(f"roster {path}, row {n}: student {sid!r} has no seed; give a seed column or a class seed")
            seed = student_seed(class_seed, sid)
        try:
            seed = int(seed)
        except (TypeError, ValueError):
            raise ValueError(f"roster {path}, row {n}: seed {seed!r} of {sid!r} is not an integer") from None
        if sid in {s.id for s in students}:
            raise ValueError(f"roster {path}, row {n}: id {sid!r} appears twice")
        if seed in seeds:
            raise ValueError(f"roster {path}, row {n}: seed {seed} of {sid!r} is also {seeds[seed]!r}'s")
        seeds[seed] = sid
        students.append(Student(id=sid, name=str(row.get("name", "")), email=str(row.get("email", "") or ""), seed=seed))
    if not students:
        raise ValueError(f"roster {path} lists no student")
    return Roster(students=students, class_seed=class_seed, notebooks=notebooks, parameters=parameters)


def write_roster(roster, path):
    """Write ``roster`` (every seed resolved) as JSON to ``path``; returns the path."""
    path = Path(path)
    path.write_text(json.dumps({"class_seed": roster.class_seed, "notebooks": roster.notebooks,
                                "parameters": roster.parameters,
                                "students": [asdict(s) for s in roster.students]}, indent=1) + "\n")
    return path


def submission_owner(path, root, stems):
    """``(student id, notebook stem or None)`` of a submitted file ``path`` under folder ``root``.

    ``root/dan/ch06_direct.ipynb`` is dan's ``ch06_direct``; in a flat folder,
    ``root/dan_ch06_direct.ipynb`` (or ``dan-ch06_direct``) is too: the longest known notebook
    stem (of ``stems``) that ends the file's name is the notebook, what comes before it the
    student. A file whose name ends in no known stem is the student named by its stem.
    """
    rel = Path(path).relative_to(root)
    stem = rel.stem
    notebook = next((s for s in sorted(stems, key=len, reverse=True) if stem == s or stem.endswith(s)), None)
    if len(rel.parts) > 1:
        return rel.parts[0], notebook
    if notebook is not None and stem != notebook:
        owner = stem[: -len(notebook)].rstrip("_-. ")
        if owner:
            return owner, notebook
    return stem, notebook
