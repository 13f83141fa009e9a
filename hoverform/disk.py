"""The on-disk cache: compiled CasADi functions (``codegen``) and large reference tables
(``reference.build``), in ``$HOVERFORM_CACHE`` or ``~/.cache/hoverform``.

Objects are kept as one file each: a pickle (protocol 5) whose NumPy arrays lie beside it
out of band, 64-byte aligned. ``load`` maps the file read-only and rebuilds the object on
the mapped bytes: nothing is copied, the arrays are read-only, and processes that load the
same file share its pages. Files are written to a temporary name and renamed into place,
so a reader never sees half a file.
"""

from __future__ import annotations

import hashlib
import mmap
import os
import pickle
import struct
from pathlib import Path

MAGIC = b"HFDISK01"
ALIGN = 64


def cache_dir() -> Path:
    return Path(os.environ.get("HOVERFORM_CACHE", Path.home() / ".cache" / "hoverform"))


def digest(*parts) -> str:
    """A 24-hex-digit SHA-256 of the parts' reprs (bytes are hashed as they are)."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else repr(part).encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def save(obj, file: Path) -> None:
    """Write ``obj`` to ``file`` (atomically: a temporary file renamed into place)."""
    buffers: list[pickle.PickleBuffer] = []
    head = pickle.dumps(obj, protocol=5, buffer_callback=buffers.append)
    raws = [b.raw() for b in buffers]
    spans, at = [], 0
    for raw in raws:
        spans.append((at, raw.nbytes))
        at += -(-raw.nbytes // ALIGN) * ALIGN
    index = pickle.dumps((head, spans), protocol=5)
    start = -(-(len(MAGIC) + 8 + len(index)) // ALIGN) * ALIGN     # where the buffers begin
    file.parent.mkdir(parents=True, exist_ok=True)
    tmp = file.with_name(f"{file.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(MAGIC + struct.pack("<Q", len(index)) + index)
        for (offset, _), raw in zip(spans, raws):
            f.seek(start + offset)
            f.write(raw)
        f.truncate(start + at)
    os.replace(tmp, file)


def load(file: Path):
    """The object ``save`` wrote to ``file``, its arrays read-only on the mapped file.
    Raises OSError, ValueError or pickle.UnpicklingError on a missing or damaged file."""
    with open(file, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise ValueError(f"{file} is not a hoverform cache file")
        (n,) = struct.unpack("<Q", f.read(8))
        head, spans = pickle.loads(f.read(n))
        start = -(-(len(MAGIC) + 8 + n) // ALIGN) * ALIGN
        mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    if spans and start + spans[-1][0] + spans[-1][1] > len(mapped):
        raise ValueError(f"{file} is truncated")
    view = memoryview(mapped)
    os.utime(file)                  # last used: ``prune`` removes the oldest first
    return pickle.loads(head, buffers=[view[start + o:start + o + n] for o, n in spans])


def prune(folder: Path, max_bytes: int, keep: Path | None = None) -> None:
    """Remove the least recently used files of ``folder`` until it holds at most ``max_bytes``
    (``keep`` is never removed)."""
    files = sorted((p for p in folder.glob("*.tables")), key=lambda p: p.stat().st_mtime, reverse=True)
    total = 0
    for p in files:
        total += p.stat().st_size
        if total > max_bytes and p != keep:
            p.unlink(missing_ok=True)
