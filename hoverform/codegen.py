"""CasADi functions compiled to C with the system compiler, cached on disk.

``function(fn)`` writes ``fn``'s generated C source, compiles it once into a
shared library named by the SHA-256 of the source and the flags (so a changed
problem gets a new library and an unchanged one is reused), and returns it
callable on NumPy buffers (:class:`CFunction`). Without a compiler, or if
compiling fails, it warns once and returns ``fn`` on CasADi's virtual machine
behind the same call (:class:`VMFunction`). Cache: ``$HOVERFORM_CACHE`` or
``~/.cache/hoverform``.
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

FLAGS = ("-fPIC", "-shared")
OPT = "-O2"     # gcc's time grows fast with a function's length: a long one is compiled at -O1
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


def library(fn: ca.Function, opt: str = OPT) -> Path | None:
    """``fn`` compiled at ``opt`` (cached by the hash of its source), or None (warned) without a compiler."""
    cc = compiler()
    if cc is None:
        _warn("no C compiler found")
        return None
    src = source(fn)
    flags = (opt, *FLAGS)
    digest = hashlib.sha256((src + " ".join(flags) + cc).encode()).hexdigest()[:20]
    lib = cache_dir() / f"{fn.name()}_{digest}.so"
    if not lib.exists():
        lib.parent.mkdir(parents=True, exist_ok=True)
        c_file = lib.with_suffix(".c")
        c_file.write_text(src)
        tmp_lib = lib.with_suffix(f".{os.getpid()}.tmp.so")
        proc = subprocess.run([cc, *flags, str(c_file), "-o", str(tmp_lib), "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            _warn(f"compiling {c_file.name} failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr else proc.returncode}")
            return None
        os.replace(tmp_lib, lib)          # atomic: concurrent jobs never load a half-written library
    return lib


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

        self.fn, self.lib, self._np = fn, lib, np
        self._f = getattr(ctypes.CDLL(str(lib)), fn.name())
        ptr = ctypes.c_void_p
        self._f.restype, self._f.argtypes = ctypes.c_int, [ptr, ptr, ptr, ptr, ctypes.c_int]
        self._arg = (ptr * max(fn.sz_arg(), 1))()       # addresses, set per call
        self._res = (ptr * max(fn.sz_res(), 1))()
        self._iw = np.zeros(max(fn.sz_iw(), 1), dtype=np.int64)
        self._w = np.zeros(max(fn.sz_w(), 1))
        self.out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, o in enumerate(self.out):
            self._res[i] = o.ctypes.data
        self._sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
        self._keep = [None] * fn.n_in()
        self._call = (ctypes.addressof(self._arg), ctypes.addressof(self._res), self._iw.ctypes.data,
                      self._w.ctypes.data, 0)

    def __call__(self, *inputs):
        np, arg, keep = self._np, self._arg, self._keep
        for i, x in enumerate(inputs):
            a = np.ascontiguousarray(x, dtype=float).ravel(order="K")
            if a.size != self._sizes[i]:
                raise ValueError(f"input {i} of {self.fn.name()} needs {self._sizes[i]} values, got {a.size}")
            keep[i] = a
            arg[i] = a.__array_interface__["data"][0]
        if self._f(*self._call):
            raise RuntimeError(f"{self.fn.name()} failed")
        return self.out

    def copy(self) -> "CFunction":
        """The same compiled function with buffers of its own (one per thread that calls it)."""
        return CFunction(self.fn, self.lib)


class VMFunction:
    """``fn`` on CasADi's virtual machine, called as a :class:`CFunction` is (nonzeros in, out)."""

    def __init__(self, fn: ca.Function):
        self.fn = fn

    def __call__(self, *inputs):
        import numpy as np

        args = [ca.DM(self.fn.sparsity_in(i), np.asarray(x, float).ravel()) for i, x in enumerate(inputs)]
        return [np.asarray(o.nonzeros()) for o in self.fn.call(args)]

    def copy(self) -> "VMFunction":
        return self


def cfunction(fn: ca.Function, opt: str = OPT) -> "CFunction | None":
    """``fn`` compiled and callable through ctypes, or None without a compiler."""
    lib = library(fn, opt)
    return None if lib is None else CFunction(fn, lib)


def function(fn: ca.Function, compile: bool = True, opt: str = OPT) -> "CFunction | VMFunction":
    """``fn`` compiled (``cfunction``), or on CasADi's VM when ``compile`` is false or it can't be."""
    c = cfunction(fn, opt) if compile else None
    return c if c is not None else VMFunction(fn)
