"""Keyed digests of the grader's files: a reference file nobody but the grader could have written.

The teacher's answers (:func:`booktools.answers.store_reference`) are kept with an HMAC-SHA256
of their content under a key only the grader reads: ``_build/.private/grader.key`` of the
checkout (mode 0600 in a folder of mode 0700), or the file named by the environment variable
``DDFILTER_GRADER_KEY``. A sandboxed notebook (:mod:`booktools.sandbox`) cannot see the key;
a file changed by anyone without it fails :func:`verify`, and the grader recomputes it and
says so.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
from pathlib import Path

__all__ = ["KEY_VARIABLE", "key_path", "grader_key", "digest", "sign", "verify"]

KEY_VARIABLE = "DDFILTER_GRADER_KEY"
"""Environment variable naming the key file (default: ``_build/.private/grader.key`` of the checkout)."""


def key_path():
    """Where the grader's key is kept (see the module's docstring)."""
    named = os.environ.get(KEY_VARIABLE)
    if named:
        return Path(named)
    from booktools.execution import repo_root

    return repo_root() / "_build" / ".private" / "grader.key"


def grader_key(path=None):
    """The grader's secret key (32 bytes), created on first use with mode 0600."""
    path = Path(path or key_path())
    path.parent.mkdir(parents=True, exist_ok=True)
    os.chmod(path.parent, 0o700)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:   # made before, or by a grader running at once: read the one that won
        key = bytes.fromhex(path.read_text().strip())
        if len(key) < 16:
            raise ValueError(f"grader key file {path} holds {len(key)} bytes; expected a 32-byte hex key "
                             f"(delete it to make a new one, then the reference files are recomputed)") from None
        return key
    key = secrets.token_bytes(32)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key


def digest(payload, key=None):
    """HMAC-SHA256 (hex) of the JSON data ``payload`` (keys sorted) under ``key`` (default :func:`grader_key`)."""
    text = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    return hmac.new(key or grader_key(), text, hashlib.sha256).hexdigest()


def sign(payload, key=None):
    """``payload`` (a dict of JSON data) with its ``"hmac"`` added."""
    return {**payload, "hmac": digest(payload, key)}


def verify(signed, key=None):
    """Whether ``signed`` (from :func:`sign`) carries the digest of its content under ``key``."""
    if not isinstance(signed, dict) or not isinstance(signed.get("hmac"), str):
        return False
    payload = {k: v for k, v in signed.items() if k != "hmac"}
    return hmac.compare_digest(signed["hmac"], digest(payload, key))
