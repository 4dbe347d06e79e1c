"""Compare two ledgers (``_build/claims.json`` of two builds: two seeds, two replica counts) row by row.

``python -m booktools.ledger_diff A B`` (or ``./run ledger-diff A B``) prints every row whose verdict
changed (old -> new, with the stability of each), the rows only one ledger has, and a count; with
``--all`` also the rows whose verdict held but whose deciding sentence changed. The exit status is 0
(the comparison is a report, not a test); a file that is not a ledger is an error (status 2).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["LedgerDiff", "load_ledger", "diff_ledgers", "diff_text", "main"]


@dataclass(frozen=True)
class LedgerDiff:
    """What changed between two ledgers: ``changed`` lists ``(id, old record, new record)`` whose verdict differs,
    ``reworded`` those whose verdict held but whose sentence changed, ``only_old`` and ``only_new`` the ids one
    ledger lacks, ``same`` the number of rows with the same verdict."""

    changed: list = field(default_factory=list)
    reworded: list = field(default_factory=list)
    only_old: list = field(default_factory=list)
    only_new: list = field(default_factory=list)
    same: int = 0


def load_ledger(path):
    """The records of a ledger file by id, checked: a JSON list of records with ``id`` and ``verdict``.

    Raises
    ------
    ValueError
        Naming the file and what is wrong with it.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = Path(d) / "claims.json"
    ...     _ = p.write_text(json.dumps([{"id": "a", "verdict": "confirmed"}]))
    ...     list(load_ledger(p))
    ['a']
    """
    path = Path(path)
    try:
        records = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable JSON ledger ({exc})") from None
    if not isinstance(records, list) or not all(isinstance(r, dict) and "id" in r and "verdict" in r
                                                for r in records):
        raise ValueError(f"{path}: a ledger is a JSON list of records with 'id' and 'verdict' (_build/claims.json)")
    out = {}
    for r in records:
        if r["id"] in out:
            raise ValueError(f"{path}: the row {r['id']!r} appears twice")
        out[r["id"]] = r
    return out


def diff_ledgers(old, new):
    """Compare two ledgers (mappings id -> record, as :func:`load_ledger` returns), in the order of ``old``.

    Examples
    --------
    >>> a = {"x": {"verdict": "refuted", "sentence": "s"}, "y": {"verdict": "confirmed", "sentence": "t"}}
    >>> b = {"x": {"verdict": "partly", "sentence": "s2"}, "z": {"verdict": "confirmed", "sentence": "u"}}
    >>> d = diff_ledgers(a, b)
    >>> [c[0] for c in d.changed], d.only_old, d.only_new, d.same
    (['x'], ['y'], ['z'], 0)
    """
    out = LedgerDiff()
    same = 0
    for cid, rec in old.items():
        if cid not in new:
            out.only_old.append(cid)
        elif new[cid]["verdict"] != rec["verdict"]:
            out.changed.append((cid, rec, new[cid]))
        else:
            same += 1
            if new[cid].get("sentence") != rec.get("sentence"):
                out.reworded.append((cid, rec, new[cid]))
    out.only_new.extend(cid for cid in new if cid not in old)
    return LedgerDiff(out.changed, out.reworded, out.only_old, out.only_new, same)


def _stab(rec):
    s = rec.get("stability")
    return "not resampled" if s is None else f"stable in {100 * s:.0f} %"


def _run(rec):
    seed, n = rec.get("seed"), rec.get("replicas")
    return f"seed {json.dumps(seed)}, replicas {json.dumps(n)}"


def diff_text(diff, show_all=False):
    """The report :func:`main` prints.

    Examples
    --------
    >>> a = {"x": {"verdict": "refuted", "sentence": "s", "stability": 0.6, "seed": 1, "replicas": 200}}
    >>> b = {"x": {"verdict": "partly", "sentence": "s2", "stability": 0.7, "seed": 7, "replicas": 200}}
    >>> print(diff_text(diff_ledgers(a, b)))
    x: refuted -> partly (stable in 60 % -> stable in 70 %; seed 1, replicas 200 -> seed 7, replicas 200)
      old: s
      new: s2
    1 row changed its verdict, 0 kept it; 0 only in the first ledger, 0 only in the second.
    """
    lines = []
    for cid, a, b in diff.changed:
        lines.append(f"{cid}: {a['verdict']} -> {b['verdict']} ({_stab(a)} -> {_stab(b)}; {_run(a)} -> {_run(b)})")
        lines.append(f"  old: {a.get('sentence', '')}")
        lines.append(f"  new: {b.get('sentence', '')}")
    if show_all:
        for cid, a, b in diff.reworded:
            lines.append(f"{cid}: {a['verdict']} (kept), sentence changed")
            lines.append(f"  old: {a.get('sentence', '')}")
            lines.append(f"  new: {b.get('sentence', '')}")
    lines += [f"only in the first ledger: {cid}" for cid in diff.only_old]
    lines += [f"only in the second ledger: {cid}" for cid in diff.only_new]
    n = len(diff.changed)
    lines.append(f"{n} row{'' if n == 1 else 's'} changed {'its' if n == 1 else 'their'} verdict, {diff.same} kept it; "
                 f"{len(diff.only_old)} only in the first ledger, {len(diff.only_new)} only in the second.")
    return "\n".join(lines)


def main(argv=None):
    """Command line: ``python -m booktools.ledger_diff OLD NEW [--all]``."""
    parser = argparse.ArgumentParser(prog="python -m booktools.ledger_diff", description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, help="the first ledger (a build's _build/claims.json)")
    parser.add_argument("new", type=Path, help="the second ledger")
    parser.add_argument("--all", action="store_true", help="also list the rows whose sentence alone changed")
    args = parser.parse_args(argv)
    try:
        diff = diff_ledgers(load_ledger(args.old), load_ledger(args.new))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(diff_text(diff, show_all=args.all))
    return 0


if __name__ == "__main__":
    sys.exit(main())
