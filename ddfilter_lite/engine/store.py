"""The folder of one stored run: verified blocks by replica index, a readable manifest, block locks.

A run's folder (``<results_dir>/<name>-<fingerprint>/``) holds its blocks
(:mod:`~ddfilter_lite.engine.blocks`), a ``manifest.json`` that says in plain JSON what is
stored, for which run, when and on what, and, while a block is being computed, its lock file.

:meth:`RunStore.scan` reads and verifies every block that holds replicas of the run: a block
that fails (damaged, short, from another seed, experiment, position or environment) is named
in a warning, moved aside into ``rejected/`` and left to be computed again. Storage is by
replica index, so blocks of any size serve any later call: a change of block size reuses every
stored replica, and only the missing indices are computed.

:meth:`RunStore.claim` takes the lock of a block before it is computed (a file created with
``O_EXCL`` naming the process, its host and the time), so two runs into one folder never compute
the same block; a lock whose process is gone (same host, dead pid) is stale and taken over.
"""

from __future__ import annotations

import json
import os
import socket
import uuid
import warnings
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ddfilter_lite.engine.blocks import BlockError, block_name, parse_block_name, read_block
from ddfilter_lite.engine.environment import describe_environment, environment_digest

__all__ = ["RunStore", "StoredBlockWarning", "missing_ranges", "claim_lock", "release_lock", "MANIFEST"]

#: The readable description of a run's folder.
MANIFEST = "manifest.json"
REJECTED = "rejected"


class StoredBlockWarning(RuntimeWarning):
    """A stored block failed its verification: it was moved aside and is computed again.

    Examples
    --------
    >>> issubclass(StoredBlockWarning, RuntimeWarning)
    True
    """


def missing_ranges(covered, n):
    """The index ranges in ``0 .. n - 1`` that no range of ``covered`` holds, in order.

    Examples
    --------
    >>> missing_ranges([range(0, 10), range(20, 30)], 35)
    [range(10, 20), range(30, 35)]
    >>> missing_ranges([range(0, 50)], 30)
    []
    """
    have = np.zeros(n, dtype=bool)
    for r in covered:
        have[r.start:min(r.stop, n)] = True
    out, i = [], 0
    while i < n:
        if have[i]:
            i += 1
            continue
        j = i
        while j < n and not have[j]:
            j += 1
        out.append(range(i, j))
        i = j
    return out


@dataclass
class RunStore:
    """The stored blocks of one run in ``folder``, believed only once verified.

    Parameters
    ----------
    folder : Path
    identity : dict
        What every block's record must hold: ``name``, ``seed`` (its normal form) and
        ``science`` (the fingerprint of the run's definition and code), plus ``environment``.
    mix_environments : bool, default False
        Accept blocks computed in another numeric environment (they are then named in the
        manifest); by default such a block is rejected and computed again here.

    Examples
    --------
    >>> import tempfile
    >>> import numpy as np
    >>> from ddfilter_lite.engine.blocks import write_block
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     store = RunStore(Path(tmp), {"name": "demo", "seed": 1, "science": "s", "environment": {}})
    ...     _ = write_block(tmp, 0, 4, {"x": np.arange(4.0)}, store.identity)
    ...     blocks, missing = store.scan(6)
    >>> [b.indices for b in blocks], missing
    ([range(0, 4)], [range(4, 6)])
    """

    folder: Path
    identity: dict
    mix_environments: bool = False
    rejected: list = field(default_factory=list)

    def _expect(self):
        expect = {k: self.identity[k] for k in ("name", "seed", "science")}
        if not self.mix_environments:
            expect["environment"] = self.identity["environment"]
        return expect

    def block_files(self):
        """The block files of the folder (by name), sorted by their first replica."""
        if not self.folder.is_dir():
            return []
        files = [(parse_block_name(p.name), p) for p in self.folder.iterdir() if p.is_file()]
        return [p for span, p in sorted((s, p) for s, p in files if s is not None)]

    def verified(self, path):
        """The block at ``path`` if it verifies, else ``None`` (it is then moved aside with a warning)."""
        try:
            return read_block(path, self._expect())
        except BlockError as err:
            self._reject(err)
            return None
        except FileNotFoundError:  # moved aside or replaced by another run meanwhile
            return None

    def _reject(self, err):
        aside = self.folder / REJECTED
        aside.mkdir(exist_ok=True)
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
        target = aside / f"{err.path.stem}.{stamp}-{uuid.uuid4().hex[:6]}.npz-rejected"
        try:
            os.replace(err.path, target)
        except FileNotFoundError:  # another run moved it first
            return
        self.rejected.append((err.path.name, err.reason))
        warnings.warn(f"stored block {self.folder.name}/{err.path.name} {err.reason}; moved aside to "
                      f"{REJECTED}/{target.name} and computed again", StoredBlockWarning, stacklevel=3)

    def scan(self, n):
        """The verified blocks holding replicas ``0 .. n - 1`` (a cover, in order) and the missing ranges.

        Every block that holds one of these replicas is verified; one that fails is moved aside with a
        :class:`StoredBlockWarning`. Blocks that overlap a block already chosen are not needed and not read.
        """
        chosen = []
        for path in self.block_files():
            start, stop = parse_block_name(path.name)
            if start >= n:
                continue
            if any(b.start <= start and stop <= b.stop for b in chosen):
                continue  # its replicas are held already (identical numbers: same seeds)
            block = self.verified(path)
            if block is not None:
                chosen.append(block)
        return chosen, missing_ranges([b.indices for b in chosen], n)

    # -- locks -----------------------------------------------------------------------------------------------------

    def _lock_path(self, start, stop):
        return self.folder / f".{block_name(start, stop)}.lock"

    def claim(self, start, stop):
        """Take the lock of block ``start .. stop - 1``: True if this process may compute it now.

        False while another live process holds it. A lock left by a process that is gone (this
        host, a dead pid) is removed and taken over.
        """
        return claim_lock(self._lock_path(start, stop)) is None

    def release(self, start, stop):
        """Remove this process's lock of the block (no error when it is gone)."""
        release_lock(self._lock_path(start, stop))

    def held(self, start, stop):
        """True while a live process other than this one holds the block's lock."""
        path = self._lock_path(start, stop)
        return path.exists() and not _stale(path)

    # -- manifest --------------------------------------------------------------------------------------------------

    def write_manifest(self, blocks, definition, n_requested):
        """Write ``manifest.json``: the run's identity and definition, and what is stored, when and on what."""
        env = self.identity["environment"]
        envs = {environment_digest(b.meta.get("environment", {})): b.meta.get("environment", {}) for b in blocks}
        manifest = {
            "run": self.identity["name"], "seed": self.identity["seed"], "science": self.identity["science"],
            "folder": self.folder.name, "definition": definition,
            "environment": env, "environment_text": describe_environment(env),
            "environments_of_blocks": {k: describe_environment(v) for k, v in envs.items()},
            "replicas_requested_last": int(n_requested),
            "blocks": [{"file": b.path.name, "replicas": [b.start, b.stop], "written": b.meta.get("written"),
                        "environment": environment_digest(b.meta.get("environment", {}))} for b in blocks],
            "rejected": [{"file": f, "reason": r} for f, r in self.rejected],
            "updated": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        tmp = self.folder / f".{MANIFEST}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp"
        tmp.write_text(json.dumps(manifest, indent=2, sort_keys=False, default=str) + "\n", encoding="utf-8")
        os.replace(tmp, self.folder / MANIFEST)


def claim_lock(path, **about):
    """Create the lock file ``path`` for this process; ``None`` when taken, else the live holder's record.

    The file is created with ``O_EXCL`` (one process wins) and holds JSON: this process's pid, its
    host, the time and the ``about`` entries (e.g. the command). A lock whose process is gone (this
    host, a dead pid) is stale: it is removed and taken over.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     lock = Path(tmp) / "x.lock"
    ...     first = claim_lock(lock, what="demo")
    ...     holder = json.loads(lock.read_text())
    ...     release_lock(lock)
    >>> first is None, holder["pid"] == os.getpid(), holder["what"], lock.exists()
    (True, True, 'demo', False)
    """
    path = Path(path)
    record = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": datetime.now(UTC).isoformat(timespec="seconds"), **about}
    # The record is written whole to a private file first and then hard-linked to ``path`` (which
    # fails when ``path`` exists, as O_EXCL does): a process killed at any instant leaves either no
    # lock or a complete one that names it, never an empty file, which only ageing could clear
    # (a resumed run then waited a minute for it).
    draft = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    draft.write_text(json.dumps(record))
    try:
        for _ in range(3):
            try:
                _link_exclusive(draft, path)
            except FileExistsError:
                if not _stale(path):
                    try:
                        return json.loads(path.read_text())
                    except (OSError, ValueError):
                        return {"pid": "?", "host": "?", "started": "?"}
                try:
                    path.unlink()
                except FileNotFoundError:
                    pass
                continue
            return None
        return {"pid": "?", "host": "?", "started": "?"}
    finally:
        draft.unlink(missing_ok=True)


def _link_exclusive(draft, path):
    """``path`` as a new name of ``draft`` (``FileExistsError`` when it exists); on a filesystem without hard
    links, an exclusive create and one write."""
    try:
        os.link(draft, path)
    except FileExistsError:
        raise
    except OSError:   # no hard links here: create exclusively, then write
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        with os.fdopen(fd, "w") as fh:
            fh.write(draft.read_text())


def release_lock(path):
    """Remove the lock file ``path`` if this process holds it (no error when it is gone or another's).

    Examples
    --------
    >>> release_lock("no-such.lock")   # nothing to release: no error
    """
    path = Path(path)
    try:
        if json.loads(path.read_text()).get("pid") == os.getpid():
            path.unlink()
    except (OSError, ValueError):
        pass


def _stale(path):
    """A lock file whose process is gone: this host and a dead pid (or an unreadable, old lock)."""
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        return True
    except (OSError, ValueError):   # being written this instant, or damaged: stale once a minute old
        try:
            return datetime.now().timestamp() - path.stat().st_mtime > 60
        except FileNotFoundError:
            return True
    if record.get("host") != socket.gethostname():
        return False
    pid = int(record.get("pid", -1))
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:   # alive, another user's
        return False
    return _zombie(pid)


def _zombie(pid):
    """Whether ``pid`` has exited but is not yet reaped by its parent (Linux's state ``Z``): ``os.kill(pid, 0)``
    still succeeds then, yet the process holds nothing; a lock naming it is stale. ``False`` where
    ``/proc`` is not there to say."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[:1] == ["Z"]
