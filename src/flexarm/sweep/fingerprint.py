"""The fingerprint of the installed flexarm code, which a sweep's workers must share with its client."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The first 16 hex digits of a SHA-256 over this flexarm's installed source and data files.

    Equal fingerprints mean the same code and packaged data, whatever the
    version string says (two editable installs at different commits share
    one). A sweep's Dask workers must match the client's.
    """
    root = Path(__file__).parents[1]  # the flexarm package
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.relative_to(root).parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]
