"""The on-disk cache: compiled CasADi functions (``codegen``) and large reference tables
(``reference.build``), in ``$HOVERFORM_CACHE`` or ``~/.cache/hoverform``.

A cache entry is a folder of named arrays (one ``.npy`` each, no pickles) and a JSON file
of scalars. ``load`` maps the arrays read-only: nothing is copied, and processes that load
the same entry share its pages. An entry is written into a temporary folder and renamed
into place, so a reader never sees half of one.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

META = "meta.json"


def cache_dir() -> Path:
    return Path(os.environ.get("HOVERFORM_CACHE", Path.home() / ".cache" / "hoverform"))


def digest(*parts) -> str:
    """A 24-hex-digit SHA-256 of the parts' reprs (bytes are hashed as they are)."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else repr(part).encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def save(folder: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write ``arrays`` and the JSON-able ``meta`` as the entry ``folder`` (atomically). If
    another process wrote the same entry first, its entry is kept."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        for name, a in arrays.items():
            np.save(tmp / f"{name}.npy", np.ascontiguousarray(a), allow_pickle=False)
        (tmp / META).write_text(json.dumps({"arrays": sorted(arrays), "meta": meta}))   # last: the entry is whole
        try:
            os.rename(tmp, folder)
        except OSError:
            if not (folder / META).exists():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def load(folder: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta) of the entry ``folder``, the arrays read-only on the mapped files.
    Raises OSError or ValueError on a missing or damaged entry."""
    info = json.loads((folder / META).read_text())
    arrays = {name: np.load(folder / f"{name}.npy", mmap_mode="r", allow_pickle=False).view(np.ndarray)
              for name in info["arrays"]}
    try:
        os.utime(folder / META)     # last used: ``prune`` removes the oldest first
    except OSError:                 # a read-only cache is still a cache
        pass
    return arrays, info["meta"]


def prune(root: Path, max_bytes: int, keep: Path | None = None) -> None:
    """Remove the least recently used entries under ``root`` until they hold at most
    ``max_bytes`` (``keep`` is never removed)."""
    entries = []
    for folder in root.iterdir():
        try:
            if folder.name.startswith("."):     # being written, or left by a process that died writing it
                if time.time() - folder.stat().st_mtime > 3600:
                    shutil.rmtree(folder, ignore_errors=True)
                continue
            used = (folder / META).stat().st_mtime
            size = sum(f.stat().st_size for f in folder.iterdir())
        except (FileNotFoundError, NotADirectoryError):     # half written, or pruned by another process
            continue
        entries.append((used, size, folder))
    total = 0
    for _, size, folder in sorted(entries, key=lambda e: e[0], reverse=True):
        total += size
        if total > max_bytes and folder != keep:
            shutil.rmtree(folder, ignore_errors=True)
