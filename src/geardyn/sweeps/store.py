"""Finished chunks of a sweep on disk: one small ``.npz`` per chunk in ``DIR/chunks/``.

Each chunk is written atomically (:func:`geardyn.io.store.atomic_write`: temporary file, fsync,
rename) the moment its task completes, so an interruption at any instant (even ``kill -9``)
leaves only whole chunks behind. File names carry the first 12 hex digits of the sweep's
fingerprint (``{fp}-{key}.npz``): chunks of another sweep in the same folder (after
``--force``) are never taken for this one's and are removed when the store is opened. Inside,
``meta`` is a JSON string (the full fingerprint and the chunk's scalar results) and the other
entries are float/int arrays, which round-trip exactly.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.io.store import atomic_write, dumps_json

CHUNK_DIR = "chunks"
_KEY = re.compile(r"^[A-Za-z0-9_.+-]+$")


class ChunkStore:
    """The chunk folder of one sweep, identified by ``fingerprint`` (a hex string)."""

    def __init__(self, folder: str | Path, fingerprint: str) -> None:
        self.folder = Path(folder) / CHUNK_DIR
        self.fingerprint = str(fingerprint)
        self.prefix = self.fingerprint[:12]
        self.folder.mkdir(parents=True, exist_ok=True)
        self._remove_foreign()

    def _remove_foreign(self) -> None:
        for p in self.folder.iterdir():
            stale_tmp = p.name.startswith(".") and p.name.endswith(".tmp")
            foreign = p.suffix == ".npz" and not p.name.startswith(self.prefix + "-")
            if stale_tmp or foreign:
                with contextlib.suppress(OSError):
                    p.unlink()

    def path(self, key: str) -> Path:
        if not _KEY.match(key):
            raise ValueError(f"chunk key {key!r} must be letters, digits and _.+-")
        return self.folder / f"{self.prefix}-{key}.npz"

    def has(self, key: str) -> bool:
        return self.path(key).is_file()

    def keys(self) -> list[str]:
        n = len(self.prefix) + 1
        return sorted(p.stem[n:] for p in self.folder.glob(f"{self.prefix}-*.npz"))

    def save(self, key: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
        """Write chunk ``key`` atomically (arrays plus JSON-ready ``meta``)."""
        doc = {"fingerprint": self.fingerprint, "key": key, **meta}
        payload = {name: np.asarray(a) for name, a in arrays.items()}
        payload["meta"] = np.frombuffer(dumps_json(doc).encode("utf-8"), dtype=np.uint8)

        def write(fh) -> None:
            buf = io.BytesIO()
            np.savez(buf, **payload)
            fh.write(buf.getvalue())

        return atomic_write(self.path(key), write)

    def load(self, key: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """``(arrays, meta)`` of chunk ``key``; ``KeyError`` if missing or of another sweep."""
        p = self.path(key)
        try:
            with np.load(p, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files if k != "meta"}
                meta = json.loads(bytes(data["meta"]).decode("utf-8"))
        except (OSError, ValueError, KeyError) as exc:
            raise KeyError(f"chunk {key}: unreadable ({exc})") from None
        if meta.get("fingerprint") != self.fingerprint:
            raise KeyError(f"chunk {key}: belongs to another sweep")
        return arrays, meta


__all__ = ["CHUNK_DIR", "ChunkStore"]
