"""One stored block of replicas: a self-describing ``.npz`` file, written atomically, verified on load.

A block holds replicas ``start .. stop - 1`` of one run, named ``replicas_<start>_<stop>.npz``
(six digits each). Beside the arrays (replicas on axis 0), its ``__block__`` entry is a JSON
record: the format, the replica indices, the seed's entropy, the run's fingerprint and name,
the numeric environment (:func:`~ddfilter_lite.engine.environment.numeric_environment`), when
it was written, and a SHA-256 checksum of every array (name, dtype, shape and bytes) and of the
record itself. :func:`read_block` believes nothing it has not checked: a file that cannot be
read, whose checksum does not match, that holds other indices than its name says, fewer rows
than its indices, or that belongs to another run or environment raises :class:`BlockError`
naming the file and the reason.

:func:`write_block` writes to a temporary name unique to the process, flushes it to disk
(``fsync``) and renames it into place (:func:`os.replace`, atomic): a run killed at any moment
leaves at most a stray temporary file, which is never read, and never a truncated block.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import uuid
import zipfile
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ddfilter_lite import _checks

__all__ = ["BLOCK_FORMAT", "run_sizes", "BlockError", "Block", "block_name", "parse_block_name", "write_block", "read_block",
           "array_checksum", "MAX_BLOCK", "BLOCKS_PER_WORKER", "default_block_size"]

#: Most replicas in one block when the caller names no size: a block is the unit of storage and of
#: resume, so an interrupted run recomputes at most this many replicas per worker.
MAX_BLOCK = 100
#: Blocks each worker gets at least, when there are replicas enough: a worker that finishes early takes
#: another block, so unequal replica times do not leave workers idle at the end.
BLOCKS_PER_WORKER = 4


def default_block_size(n_mc, n_workers=1, client=None):
    """Replicas per block when the caller names no size: it scales with the run and with its workers.

    :math:`\\min(\\text{MAX\\_BLOCK}, \\lceil n_{mc} / (4 w) \\rceil)` replicas, at least 1, for
    :math:`w` workers: ``n_workers`` processes, or the workers of ``client``'s Dask cluster when it is
    given (``n_workers`` is then ignored, as by the runner). The size changes nothing stored: replicas
    are stored and reused by index, whatever the block they were computed in.

    Examples
    --------
    >>> default_block_size(1000, 2), default_block_size(200, 2), default_block_size(30), default_block_size(5, 8)
    (100, 25, 8, 1)
    """
    workers = n_workers
    if client is not None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
    return max(1, min(MAX_BLOCK, math.ceil(n_mc / (BLOCKS_PER_WORKER * workers))))


def run_sizes(n_mc, block_size=None, n_workers=1, client=None, block_label="block_size"):
    """The sizes of a run checked at the door: ``(n_mc, block_size, n_workers)``, each a whole number of at least 1.

    ``block_size`` ``None`` is :func:`default_block_size`; ``block_label`` is the name the caller's
    argument has in an error (``chunk_size`` for the runs of the comparison).

    Examples
    --------
    >>> run_sizes(400, None, 2), run_sizes(6, 4)
    ((400, 50, 2), (6, 4, 1))
    >>> run_sizes(6, 1.5, block_label="chunk_size")
    Traceback (most recent call last):
        ...
    ValueError: chunk_size must be a whole number; got 1.5
    """
    n_mc = _checks.count(n_mc, "n_mc")
    n_workers = _checks.worker_count(n_workers)
    block_size = (default_block_size(n_mc, n_workers, client) if block_size is None
                  else _checks.count(block_size, block_label))
    return n_mc, block_size, n_workers

#: Version of the block layout; a block of another format is not read.
BLOCK_FORMAT = 1
_META = "__block__"
_NAME = re.compile(r"^replicas_(\d{6,})_(\d{6,})\.npz$")


class BlockError(ValueError):
    """A stored block that cannot be believed; ``path`` names the file and ``reason`` says why.

    Examples
    --------
    >>> from pathlib import Path
    >>> err = BlockError(Path("run/replicas_000000_000010.npz"), "damaged")
    >>> str(err)
    'replicas_000000_000010.npz: damaged'
    """

    def __init__(self, path, reason):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{self.path.name}: {reason}")


@dataclass(frozen=True)
class Block:
    """A verified block: replicas ``start .. stop - 1`` with their arrays and record.

    Examples
    --------
    >>> import numpy as np
    >>> b = Block(Path("x.npz"), 10, 12, {"fit": np.zeros((2, 1))}, {})
    >>> b.n, list(b.indices)
    (2, [10, 11])
    """

    path: Path
    start: int
    stop: int
    arrays: dict
    meta: dict

    @property
    def n(self):
        return self.stop - self.start

    @property
    def indices(self):
        return range(self.start, self.stop)


def block_name(start, stop):
    """The file name of the block of replicas ``start .. stop - 1``.

    Examples
    --------
    >>> block_name(0, 50), parse_block_name("replicas_000050_000100.npz")
    ('replicas_000000_000050.npz', (50, 100))
    """
    return f"replicas_{int(start):06d}_{int(stop):06d}.npz"


def parse_block_name(name):
    """``(start, stop)`` of a block file name, or ``None`` when ``name`` is not one (:func:`block_name`).

    Examples
    --------
    >>> parse_block_name("replicas_000010_000020.npz"), parse_block_name(".replicas_000010_000020.1-ab.tmp")
    ((10, 20), None)
    """
    m = _NAME.match(name)
    if not m:
        return None
    start, stop = int(m.group(1)), int(m.group(2))
    return (start, stop) if stop > start else None


def array_checksum(arrays, meta):
    """SHA-256 of every array (sorted by name: name, dtype, shape, bytes) and of the record ``meta``
    (canonical JSON, without its own ``checksum``).

    Examples
    --------
    >>> import numpy as np
    >>> a = array_checksum({"x": np.arange(3.0)}, {"start": 0})
    >>> a == array_checksum({"x": np.arange(3.0)}, {"start": 0}), a == array_checksum({"x": np.arange(3.0)}, {"start": 1})
    (True, False)
    """
    h = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(arr.dtype.str.encode())
        h.update(repr(arr.shape).encode())
        h.update(arr.tobytes())
    h.update(json.dumps({k: v for k, v in meta.items() if k != "checksum"}, sort_keys=True).encode())
    return h.hexdigest()


def write_block(folder, start, stop, arrays, meta):
    """Store ``arrays`` (replicas on axis 0) as the block ``start .. stop - 1`` in ``folder``, atomically.

    ``meta`` (JSON-ready: the run's identity and environment) is completed with the format, the
    indices, the time and the checksum. Returns the path.

    Examples
    --------
    >>> import tempfile
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = write_block(folder, 0, 2, {"x": np.array([1.0, 2.0])}, {"fingerprint": "f"})
    ...     block = read_block(path, {"fingerprint": "f"})
    >>> path.name, block.arrays["x"].tolist(), block.meta["indices"]
    ('replicas_000000_000002.npz', [1.0, 2.0], [0, 2])
    """
    path = Path(folder) / block_name(start, stop)
    n = stop - start
    for name, arr in arrays.items():
        if np.shape(arr)[:1] != (n,):
            raise ValueError(f"array {name!r} of block {path.name} must have {n} rows; got shape {np.shape(arr)}")
    meta = {**meta, "format": BLOCK_FORMAT, "indices": [int(start), int(stop)],
            "written": datetime.now(UTC).isoformat(timespec="seconds")}
    meta["checksum"] = array_checksum(arrays, meta)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays, **{_META: np.array(json.dumps(meta, sort_keys=True))})
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_block(path, expect):
    """The block stored at ``path``, verified; :class:`BlockError` naming the file and the reason otherwise.

    Parameters
    ----------
    path : path
        A file named by :func:`block_name`.
    expect : dict
        Entries the block's record must hold with these values, e.g. ``{"fingerprint": ...,
        "seed": ...}``; the first that differs is named in the error (``"seed"``: from another
        seed; ``"fingerprint"``: from another experiment or code; ``"environment"``: computed
        in another numeric environment).

    Returns
    -------
    Block

    Examples
    --------
    A block copied into another position is refused:

    >>> import tempfile
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = write_block(folder, 0, 2, {"x": np.array([1.0, 2.0])}, {})
    ...     moved = path.rename(path.with_name(block_name(2, 4)))
    ...     read_block(moved, {})
    Traceback (most recent call last):
        ...
    ddfilter_lite.engine.blocks.BlockError: replicas_000002_000004.npz: holds replicas 0..1, not those its name says (2..3)
    """
    path = Path(path)
    span = parse_block_name(path.name)
    if span is None:
        raise BlockError(path, "not a block file name (replicas_<start>_<stop>.npz)")
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as f:   # closed even when not a zip
            stored = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, RuntimeError) as exc:
        raise BlockError(path, f"damaged, it cannot be read ({type(exc).__name__}: {exc})") from None
    if _META not in stored:
        raise BlockError(path, "has no record (__block__): written by an older version or not a block")
    try:
        meta = json.loads(str(stored.pop(_META)))
    except ValueError:
        raise BlockError(path, "damaged: its record is not JSON") from None
    if meta.get("format") != BLOCK_FORMAT:
        raise BlockError(path, f"block format {meta.get('format')!r}, not {BLOCK_FORMAT}")
    if meta.get("checksum") != array_checksum(stored, meta):
        raise BlockError(path, "damaged: the checksum of its arrays and record does not match")
    start, stop = span
    held = meta.get("indices")
    if held != [start, stop]:
        a, b = (held[0], held[1] - 1) if isinstance(held, list) and len(held) == 2 else ("?", "?")
        raise BlockError(path, f"holds replicas {a}..{b}, not those its name says ({start}..{stop - 1})")
    for name, arr in stored.items():
        if arr.shape[:1] != (stop - start,):
            raise BlockError(path, f"short: array {name!r} has {arr.shape[0] if arr.ndim else 0} rows "
                                   f"for {stop - start} replicas")
    for key, want in expect.items():
        if meta.get(key) != want:
            raise BlockError(path, _mismatch(key, meta.get(key), want))
    return Block(path, start, stop, stored, meta)


def _mismatch(key, got, want):
    if key == "seed":
        return f"from another seed ({got!r}, this run's is {want!r})"
    if key == "environment":
        from ddfilter_lite.engine.environment import describe_environment

        return (f"computed in another numeric environment ({describe_environment(got or {})}; "
                f"this run's: {describe_environment(want)})")
    if key == "fingerprint":
        return f"from another experiment or code (fingerprint {got!r}, this run's is {want!r})"
    if key == "name":
        return f"from another run ({got!r}, this one is {want!r})"
    return f"{key} is {got!r}, not {want!r}"
