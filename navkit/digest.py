"""Content hashes of weight files, for provenance records."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path


def files_digest(paths: Iterable[str | Path]) -> str:
    """SHA-256 (first 16 hex digits) over the bytes of ``paths`` in the given order, each
    prefixed by its file name, so a retrained checkpoint or an edited layout record at the
    same path gets another hash. Missing files are skipped (their absence is hashed)."""
    h = hashlib.sha256()
    for p in map(Path, paths):
        h.update(p.name.encode() + b"\0")
        if p.is_file():
            with p.open("rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
        else:
            h.update(b"<missing>")
    return h.hexdigest()[:16]
