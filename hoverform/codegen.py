"""CasADi functions compiled to C with the system compiler, cached on disk.

``compiled(fn)`` writes ``fn``'s generated C source, compiles it once into a
shared library named by the SHA-256 of the source (so a changed problem gets a
new library and an unchanged one is reused), and returns it loaded as a CasADi
``external``. Without a compiler, or if compiling fails, it warns once and
returns ``fn`` unchanged. Cache: ``$HOVERFORM_CACHE`` or ``~/.cache/hoverform``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from .disk import cache_dir

FLAGS = ("-O2", "-fPIC", "-shared")
_warned = False


def compiler() -> str | None:
    """The C compiler to use ($CC, else cc or gcc on PATH), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def _warn(msg: str) -> None:
    global _warned
    if not _warned:
        warnings.warn(f"hoverform.codegen: {msg}; using the CasADi virtual machine instead", RuntimeWarning,
                      stacklevel=3)
        _warned = True


def source(fn: ca.Function) -> str:
    """The C source CasADi generates for ``fn``."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{fn.name()}.c").read_text()


def compiled(fn: ca.Function) -> ca.Function:
    """``fn`` as compiled C (cached by the hash of its source), or ``fn`` itself as fallback."""
    cc = compiler()
    if cc is None:
        _warn("no C compiler found")
        return fn
    src = source(fn)
    digest = hashlib.sha256((src + " ".join(FLAGS) + cc).encode()).hexdigest()[:20]
    lib = cache_dir() / f"{fn.name()}_{digest}.so"
    if not lib.exists():
        lib.parent.mkdir(parents=True, exist_ok=True)
        c_file = lib.with_suffix(".c")
        c_file.write_text(src)
        tmp_lib = lib.with_suffix(f".{os.getpid()}.tmp.so")
        proc = subprocess.run([cc, *FLAGS, str(c_file), "-o", str(tmp_lib), "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            _warn(f"compiling {c_file.name} failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr else proc.returncode}")
            return fn
        os.replace(tmp_lib, lib)          # atomic: concurrent jobs never load a half-written library
    return ca.external(fn.name(), str(lib))


class CFunction:
    """A compiled CasADi function called through ctypes on NumPy buffers (no copies).

    ``cfun(*inputs)`` takes arrays holding each input's nonzeros (column-major
    for dense matrices) and returns views of preallocated output buffers (the
    outputs' nonzeros, column-major): valid until the next call. Use for hot
    loops where CasADi's own Python call (argument conversion) dominates.
    """

    def __init__(self, fn: ca.Function, lib: Path):
        import ctypes

        import numpy as np

        self.fn, self._np = fn, np
        self._dll = ctypes.CDLL(str(lib))
        self._f = getattr(self._dll, fn.name())
        self._f.restype = ctypes.c_int
        dbl_p = ctypes.POINTER(ctypes.c_double)
        self._arg = (dbl_p * max(fn.sz_arg(), 1))()
        self._res = (dbl_p * max(fn.sz_res(), 1))()
        self._iw = np.zeros(max(fn.sz_iw(), 1), dtype=np.int64)
        self._w = np.zeros(max(fn.sz_w(), 1))
        self.out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, o in enumerate(self.out):
            self._res[i] = o.ctypes.data_as(dbl_p)
        self._keep = [None] * fn.n_in()
        self._dbl_p = dbl_p
        self._iw_p = self._iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong))
        self._w_p = self._w.ctypes.data_as(dbl_p)

    def __call__(self, *inputs):
        np = self._np
        for i, x in enumerate(inputs):
            a = np.ascontiguousarray(x, dtype=float).ravel(order="K")
            if a.size != self.fn.nnz_in(i):
                raise ValueError(f"input {i} of {self.fn.name()} needs {self.fn.nnz_in(i)} values, got {a.size}")
            self._keep[i] = a
            self._arg[i] = a.ctypes.data_as(self._dbl_p)
        if self._f(self._arg, self._res, self._iw_p, self._w_p, 0):
            raise RuntimeError(f"{self.fn.name()} failed")
        return self.out


def cfunction(fn: ca.Function) -> "CFunction | None":
    """``fn`` compiled and callable through ctypes, or None without a compiler."""
    ext = compiled(fn)
    if ext is fn:
        return None
    digest = hashlib.sha256((source(fn) + " ".join(FLAGS) + compiler()).encode()).hexdigest()[:20]
    return CFunction(fn, cache_dir() / f"{fn.name()}_{digest}.so")
