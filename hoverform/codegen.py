"""CasADi functions compiled to C with the system compiler, cached on disk.

``function(fn)`` writes ``fn``'s generated C source, compiles it once into a
shared library named by the SHA-256 of the source and the flags (so a changed
problem gets a new library and an unchanged one is reused), and returns it
callable on NumPy buffers (:class:`CFunction`). Without a compiler, or if
compiling fails, it warns once and returns ``fn`` on CasADi's virtual machine
behind the same call (:class:`VMFunction`). Cache: ``$HOVERFORM_CACHE`` or
``~/.cache/hoverform``.

``batched(fn, n)`` evaluates an SX function on n blocks of inputs: compiled
from fn's own instructions so that each instruction works on ``LANES`` blocks
at once, in the lanes of one SIMD vector (GCC's and Clang's vector types;
:class:`LaneFunction`), else CasADi's ``map`` compiled as above.
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import warnings
import weakref
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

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


def _warn(msg: str, fallback: str = "the CasADi virtual machine") -> None:
    global _warned
    if not _warned:
        warnings.warn(f"hoverform.codegen: {msg}; using {fallback} instead", RuntimeWarning, stacklevel=3)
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
    src = source(fn)
    return _compile(fn.name(), src, lambda: src, (opt, *FLAGS))


def _compile(name: str, key: str, src: Callable[[], str], flags: tuple[str, ...],
             fallback: str = "the CasADi virtual machine", wait: bool = True, parts: int = 1) -> Path | None:
    """The shared library of the C source ``src()``, cached by the hash of ``key`` (which names the
    source: written only for a library not yet compiled), the flags, the compiler and the CPU; or
    None (warned once) without a compiler or where compiling fails. With ``wait`` false the
    compiler is only started (in its own process; None): the next call for the same library
    waits for it. ``parts`` > 1: the source is compiled as that many objects at once, one
    process each (``-DHV_PARTS``, ``-DHV_PART``: lanes_source's pieces), then linked."""
    cc = compiler()
    if cc is None:
        _warn("no C compiler found", fallback)
        return None
    digest = hashlib.sha256((key + " ".join(flags) + cc + _cpu()).encode()).hexdigest()[:20]
    lib = cache_dir() / f"{name}_{digest}.so"
    if lib not in _started:
        if lib.exists():
            return lib
        lib.parent.mkdir(parents=True, exist_ok=True)
        c_file, tmp_lib = lib.with_suffix(".c"), lib.with_suffix(f".{os.getpid()}.tmp.so")
        c_file.write_text(src())
        objs = [lib.with_suffix(f".{os.getpid()}.{i}.o") for i in range(parts)] if parts > 1 else []
        jobs = ([[cc, *flags, "-c", f"-DHV_PARTS={parts}", f"-DHV_PART={i}", str(c_file), "-o", str(o)]
                 for i, o in enumerate(objs)] or [[cc, *flags, str(c_file), "-o", str(tmp_lib), "-lm"]])
        _started[lib] = ([_run(job) for job in jobs], objs, tmp_lib, cc, flags)
    if not wait:
        return None
    return _finish(lib, fallback)


def _finish(lib: Path, fallback: str | None) -> Path | None:
    """Wait for the compilers started for ``lib``, link its parts, and put it in the cache; None
    where they failed (warned, naming ``fallback``, unless it is None)."""
    procs, objs, tmp_lib, cc, flags = _started.pop(lib)
    err = _failure(procs)
    if objs:
        if err is None:
            err = _failure([_run([cc, *flags, *map(str, objs), "-o", str(tmp_lib), "-lm"])])
        for o in objs:
            o.unlink(missing_ok=True)
    if err is not None:
        if fallback is not None:
            _warn(f"compiling {lib.with_suffix('.c').name} failed: {err}", fallback)
        return None
    os.replace(tmp_lib, lib)          # atomic: concurrent jobs never load a half-written library
    return lib


@atexit.register
def _finish_started() -> None:
    """At exit, the compiles started but never waited for (a ``prepare`` whose library no one
    loaded: a plant never stepped, a validation never built) finished into the cache, not left
    running with their library lost."""
    for lib in list(_started):
        _finish(lib, None)


#: library -> (its compilers' processes, their objects, the file it writes, compiler, flags): not yet waited for
_started: dict = {}


def _run(cmd: list[str]) -> subprocess.Popen:
    return subprocess.Popen(cmd, text=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _failure(procs: list[subprocess.Popen]) -> str | None:
    """The last line of the first failing process's errors (each waited for), or None."""
    errs = [(p.communicate()[1], p.returncode) for p in procs]
    return next(((e.strip().splitlines() or [str(rc)])[-1] for e, rc in errs if rc != 0), None)


@functools.cache
def _cpu() -> str:
    """This CPU's feature flags (a library built with -march=native runs only where they hold)."""
    try:
        with open("/proc/cpuinfo") as f:
            return next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        return ""


class CFunction:
    """A compiled CasADi function called through ctypes on NumPy buffers (no copies).

    ``cfun(*inputs)`` takes arrays holding each input's nonzeros (column-major
    for dense matrices) and returns views of preallocated output buffers (the
    outputs' nonzeros, column-major): valid until the next call. Use for hot
    loops where CasADi's own Python call (argument conversion) dominates.
    """

    def __init__(self, fn: ca.Function, lib: Path):
        self.fn, self.lib = fn, lib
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
        arg, keep = self._arg, self._keep
        for i, x in enumerate(inputs):
            a = np.ascontiguousarray(x, dtype=float).ravel(order="K")
            if a.size != self._sizes[i]:
                raise ValueError(f"input {i} of {self.fn.name()} needs {self._sizes[i]} values, got {a.size}")
            keep[i] = a
            arg[i] = _address(a)
        if self._f(*self._call):
            raise RuntimeError(f"{self.fn.name()} failed")
        return self.out


class VMFunction:
    """``fn`` on CasADi's virtual machine, called as a :class:`CFunction` is (nonzeros in, out)."""

    def __init__(self, fn: ca.Function):
        self.fn = fn

    def __call__(self, *inputs):
        args = [ca.DM(self.fn.sparsity_in(i), np.asarray(x, float).ravel()) for i, x in enumerate(inputs)]
        return [np.asarray(o.nonzeros()) for o in self.fn.call(args)]


def cfunction(fn: ca.Function, opt: str = OPT) -> "CFunction | None":
    """``fn`` compiled and callable through ctypes, or None without a compiler."""
    lib = library(fn, opt)
    return None if lib is None else CFunction(fn, lib)


def function(fn: ca.Function, compile: bool = True, opt: str = OPT) -> "CFunction | VMFunction":
    """``fn`` compiled (``cfunction``), or on CasADi's VM when ``compile`` is false or it can't be."""
    c = cfunction(fn, opt) if compile else None
    return c if c is not None else VMFunction(fn)


# -- many blocks at once: one SIMD lane a block ---------------------------------------


def simd_doubles(flags: str | None = None) -> int:
    """Doubles in one SIMD register of this CPU (``flags``: its /proc/cpuinfo flags line): 8 with
    AVX-512, 4 with AVX, else 2 (SSE2, NEON)."""
    have = set((_cpu() if flags is None else flags).split())
    return 8 if "avx512f" in have else 4 if "avx" in have else 2


#: blocks an instruction works on: one SIMD register of doubles. Wider vectors than the register
#: cost far more than they give (measured on an AVX2 CPU, the 1024-member linearisation at -Og:
#: 8 lanes 15.5 ms a call and 18 s to compile, 4 lanes 1.8 ms and 1.6 s; the same bits)
LANES = simd_doubles()
SEGMENT = 400     # instructions a C function: gcc's register allocation grows faster than the length
PART = 4000       # instructions that are worth a compiler process of their own (one a core at most)
#: -Og: the lanes' straight-line code compiles 2.5x faster than at -O1 and runs as fast (measured);
#: no fused multiply-add: CasADi's VM's bits
LANE_FLAGS = ("-Og", "-march=native", "-ffp-contract=off", *FLAGS)
_ARITH = {ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}", ca.OP_DIV: "{0} / {1}",
          ca.OP_NEG: "-{0}", ca.OP_SQ: "{0} * {0}", ca.OP_TWICE: "{0} + {0}", ca.OP_INV: "1.0 / {0}",
          ca.OP_ASSIGN: "{0}", ca.OP_FABS: "ABS({0})",
          ca.OP_FMAX: "PICK(({0} >= {1}) | ({1} != {1}), {0}, {1})",     # C's fmax, fmin: a NaN operand
          ca.OP_FMIN: "PICK(({0} <= {1}) | ({1} != {1}), {0}, {1})",     # loses; of +-0 the first (CasADi 3.8's VM)
          ca.OP_IF_ELSE_ZERO: "PICK({0} != 0.0, {1}, ZERO)",
          ca.OP_LT: "ONE({0} < {1})", ca.OP_LE: "ONE({0} <= {1})", ca.OP_EQ: "ONE({0} == {1})",
          ca.OP_NE: "ONE({0} != {1})", ca.OP_NOT: "ONE({0} == 0.0)",
          ca.OP_AND: "ONE(({0} != 0.0) & ({1} != 0.0))", ca.OP_OR: "ONE(({0} != 0.0) | ({1} != 0.0))"}
#: lanes have no branches: a comparison gives a mask (all bits set where true), and these select by it
_MACROS = ("#define ZERO ((hv){})",
           "#define PICK(m, a, b) ((hv)(((hm)(a) & (m)) | ((hm)(b) & ~(m))))",     # a where m, else b
           "#define ONE(m) PICK(m, ZERO + 1.0, ZERO)",
           "#define ABS(a) ((hv)((hm)(a) & ((hm){} + 0x7fffffffffffffffLL)))")     # the sign bit cleared
#: C libm functions (the same as the VM calls), applied lane by lane
_LIBM = {ca.OP_SQRT: "sqrt", ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_EXP: "exp",
         ca.OP_LOG: "log", ca.OP_TANH: "tanh", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh", ca.OP_ATAN: "atan",
         ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_FLOOR: "floor", ca.OP_CEIL: "ceil", ca.OP_ERF: "erf",
         ca.OP_POW: "pow", ca.OP_ATAN2: "atan2", ca.OP_FMOD: "fmod", ca.OP_HYPOT: "hypot"}    # lane by lane


_OPS = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, *_ARITH, *_LIBM}     # the instructions the lanes have
_EMITTER = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()     # this module: a changed emitter recompiles


class Unsupported(Exception):
    """An instruction the lanes do not have (OP_PRINTME, OP_SIGN...), or a function not of SX."""


def _unsupported(fn: ca.Function) -> str | None:
    """Why the lanes cannot take ``fn`` (not SX, or an instruction they lack), or None."""
    if not fn.is_a("SXFunction"):
        return f"{fn.name()} is not an SX function"
    op = next((op for op in map(fn.instruction_id, range(fn.n_instructions())) if op not in _OPS), None)
    return None if op is None else f"{fn.name()}: instruction {op} has no lanes"


_READ: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _read(fn: ca.Function) -> tuple[str | None, str]:
    """(``_unsupported(fn)``, fn's serialization): read once a function, which ``prepare`` and
    then ``batched`` both make (0.1-0.2 s for the fused linearisation)."""
    if fn not in _READ:
        why = _unsupported(fn)
        _READ[fn] = why, ("" if why is not None else fn.serialize())
    return _READ[fn]


def _literal(c: float) -> str:
    return "INFINITY" if c == math.inf else "(-INFINITY)" if c == -math.inf else "NAN" if c != c else c.hex()


def lanes_source(fn: ca.Function, lanes: int, shared=()) -> str:
    """C source of ``fn`` on n blocks, ``lanes`` at a time: ``int NAME(const double** arg,
    double** res, long long n)``, input i n rows of its nonzeros one after the other (one row
    for the ``shared`` inputs), each output n rows. The last group of lanes ends at block n - 1
    and overlaps the one before (n >= lanes), so no block is padded. The instructions are
    fn's own (OP_INPUT, OP_CONST, arithmetic...), each on a vector of ``lanes`` doubles, in
    functions of SEGMENT instructions sharing one work array; Unsupported where fn has an
    instruction the lanes do not."""
    why = _unsupported(fn)
    if why is not None:
        raise Unsupported(why)
    W, name, shared = lanes, fn.name(), set(shared)
    nin = [fn.nnz_in(i) for i in range(fn.n_in())]
    nout = [fn.nnz_out(i) for i in range(fn.n_out())]
    code = [(fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k))
            for k in range(fn.n_instructions())]
    local = _locals(code)
    value = {}          # work slot -> the C name of the value it holds now
    body = []
    for k, (op, a, o) in enumerate(code):
        arg = [value[j] for j in a] if op not in (ca.OP_INPUT, ca.OP_CONST) else []
        if op != ca.OP_OUTPUT:
            out = f"t{k}" if local[k] else f"w[{o[0]}]"
            value[o[0]] = out
            out = f"hv {out}" if local[k] else out
        if op == ca.OP_INPUT:
            i, j = a
            at = [j] * W if i in shared else [l * nin[i] + j for l in range(W)]     # a shared one in every lane
            rhs = "(hv){" + ", ".join(f"x{i}[{x}]" for x in at) + "}"
            body.append(f"{out} = {rhs};")
        elif op == ca.OP_OUTPUT:
            i, j = o
            body.append(" ".join(f"y{i}[{l * nout[i] + j}] = {arg[0]}[{l}];" for l in range(W)))
        elif op == ca.OP_CONST:
            body.append(f"{out} = ZERO + {_literal(fn.instruction_constant(k))};")
        elif op in _ARITH:
            body.append(f"{out} = " + _ARITH[op].format(*arg) + ";")
        else:           # _LIBM (_unsupported let no other through)
            lhs = value[o[0]]
            decl = f"hv {lhs}; " if local[k] else ""
            args = ", ".join(f"{x}[l]" for x in arg)
            body.append(f"{decl}for (int l = 0; l < {W}; l++) {lhs}[l] = {_LIBM[op]}({args});")
    xs = ", ".join([f"const double* restrict x{i}" for i in range(len(nin))]
                   + [f"double* restrict y{i}" for i in range(len(nout))])
    at = ", ".join([f"arg[{i}]" + ("" if i in shared else f" + b * {nin[i]}") for i in range(len(nin))]
                   + [f"res[{i}] + b * {nout[i]}" for i in range(len(nout))])
    segments = [body[i:i + SEGMENT] for i in range(0, len(body), SEGMENT)]
    L = ["#include <math.h>", "#include <stdlib.h>",
         f"typedef double hv __attribute__((vector_size({8 * W})));",
         f"typedef long long hm __attribute__((vector_size({8 * W})));", *_MACROS]
    # compiled whole, or in HV_PARTS pieces (-DHV_PARTS=P -DHV_PART=i, objects linked): segment s in piece s % P
    seg = f"void __attribute__((noinline, visibility(\"hidden\"))) {name}_seg{{}}(hv* restrict w, {xs})"
    L += [seg.format(s) + ";" for s in range(len(segments))]
    for s, lines in enumerate(segments):
        L += [f"#if !defined(HV_PARTS) || {s} % HV_PARTS == HV_PART", seg.format(s) + " {",
              *("  " + b for b in lines), "}", "#endif"]
    L += ["#if !defined(HV_PARTS) || HV_PART == 0", f"int {name}(const double** arg, double** res, long long n) {{",
          f"  if (n < {W}) return 2;     /* fewer blocks than lanes */",
          f"  hv* w = aligned_alloc(sizeof(hv), {max(fn.sz_w(), 1)} * sizeof(hv));",
          "  if (!w) return 1;",
          f"  for (long long g = 0; g < n; g += {W}) {{",
          f"    long long b = g + {W} <= n ? g : n - {W};"]
    L += [f"    {name}_seg{s}(w, {at});" for s in range(len(segments))]
    L += ["  }", "  free(w);", "  return 0;", "}", "#endif"]
    return "\n".join(L) + "\n"


def _locals(code: list) -> list[bool]:
    """Per instruction: whether its value is read only in its own segment (of SEGMENT
    instructions), so that it can live in a local variable (a register) and not in the work
    array that the segments share."""
    local, writer = [True] * len(code), {}
    for k, (op, a, o) in enumerate(code):
        if op not in (ca.OP_INPUT, ca.OP_CONST):
            for j in a:
                if writer[j] // SEGMENT != k // SEGMENT:
                    local[writer[j]] = False
        if op != ca.OP_OUTPUT:
            writer[o[0]] = k
    return local


class LaneFunction:
    """An SX function compiled to run on n blocks, ``lanes`` at a time (:func:`lanes_source`).

    ``lf(*inputs)``: input i as n rows of its nonzeros ((n, nnz_i), C order; one row for the
    ``shared`` ones); returns each output as a new (n, nnz_out) array (views of one new buffer),
    or with ``reuse`` as views of one buffer kept for every call (valid until the next call: for
    outputs used up before it, without a buffer and its views made each call).
    The same arithmetic as CasADi's VM, lane by lane (no fused multiply-add), so the same bits.
    An input that is the very array of the last call (a constant) keeps its address."""

    def __init__(self, fn: ca.Function, n: int, lib: Path, lanes: int, shared=(), reuse: bool = False):
        self.fn, self.n, self.lanes, self.shared = fn, n, lanes, set(shared)
        self._f = getattr(ctypes.CDLL(str(lib)), fn.name())
        self._f.restype, self._f.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_longlong]
        self._sizes = [fn.nnz_in(i) * (1 if i in self.shared else n) for i in range(fn.n_in())]
        self._nout = [fn.nnz_out(i) for i in range(fn.n_out())]
        self._at = np.cumsum([0] + [n * m for m in self._nout]).tolist()    # each output's start in the buffer
        self._arg = (ctypes.c_void_p * fn.n_in())()
        self._res = (ctypes.c_void_p * fn.n_out())()
        self._last = [None] * fn.n_in()      # the arrays whose addresses _arg holds (where no copy was made)
        self._kept = self._outputs() if reuse else None

    def _outputs(self) -> list[np.ndarray]:
        """A new buffer of every output, its address in ``_res``: the outputs as its views."""
        at, n = self._at, self.n
        buf = np.empty(at[-1])
        base = _address(buf)
        for i in range(len(self._nout)):
            self._res[i] = base + 8 * at[i]
        return [buf[at[i]:at[i + 1]].reshape(n, m) for i, m in enumerate(self._nout)]

    @classmethod
    def make(cls, fn: ca.Function, n: int, shared=(), wait: bool = True, reuse: bool = False,
             fallback: str = "CasADi's map") -> "LaneFunction | None":
        """``fn`` on n blocks in lanes, or None where it has no lanes (Unsupported) or fails to
        compile (warning once that ``fallback`` is used instead); with ``wait`` false, None
        after starting its compiler (``prepare``)."""
        lanes = min(LANES, 1 << int(math.log2(n)))
        why, serialized = _read(fn)
        if why is not None:
            return None      # checked without writing the source
        # the library is named by fn itself and by this emitter's code, not by the source: a
        # library compiled before is loaded without writing its 20 000 lines again
        key = f"{serialized} {lanes} {sorted(set(shared))} {_EMITTER}"
        parts = min(os.cpu_count() or 1, 1 + fn.n_instructions() // PART)
        lib = _compile(f"{fn.name()}_lanes{lanes}", key, lambda: lanes_source(fn, lanes, shared), LANE_FLAGS,
                       fallback=fallback, wait=wait, parts=parts)
        return None if lib is None else cls(fn, n, lib, lanes, shared, reuse)

    def __call__(self, *inputs) -> list[np.ndarray]:
        last, arg, sizes, keep = self._last, self._arg, self._sizes, []
        for i, x in enumerate(inputs):
            if x is last[i]:
                continue
            a = np.ascontiguousarray(x, dtype=float)
            if a.size != sizes[i]:
                raise ValueError(f"input {i} of {self.fn.name()} needs {sizes[i]} values, got {a.size}")
            arg[i] = _address(a)
            if a is x:
                last[i] = x
            else:
                last[i] = None
                keep.append(a)      # a copy: alive until the call is done (the caller holds x)
        out = self._kept or self._outputs()
        if self._f(self._arg, self._res, self.n):     # n >= lanes by make(): only malloc can fail
            raise RuntimeError(f"{self.fn.name()} failed (no memory for its work array)")
        return out


def _address(a: np.ndarray) -> int:
    """The address of a contiguous array's data: 0.7 us through ctypes' buffer view, where
    ``a.ctypes.data`` (and ``__array_interface__``) take 2-5 us; that for a read-only array."""
    try:
        return ctypes.addressof(ctypes.c_double.from_buffer(a))
    except (TypeError, ValueError):      # read-only, or empty
        return a.ctypes.data


class MappedFunction:
    """``fn`` on n blocks as CasADi's ``map`` (compiled or on its VM), called as a LaneFunction."""

    def __init__(self, fn: ca.Function, n: int, shared=(), compile: bool = True, opt: str = OPT,
                 reuse: bool = False):
        self.n, self.reuse = n, reuse
        mapped = fn.map(f"{fn.name()}_{n}", "serial", n, sorted(shared), []) if n > 1 else fn
        self.call = function(mapped, compile, opt)

    def __call__(self, *inputs) -> list[np.ndarray]:
        out = [np.reshape(o, (self.n, -1)) for o in self.call(*inputs)]
        return out if self.reuse else [o.copy() for o in out]


def prepare(fn: ca.Function, n: int, shared=(), compile: bool = True) -> None:
    """Start compiling what ``batched(fn, n, shared)`` needs, in the background: compiles started
    before other work (another function's compile) run beside it on another core."""
    if compile and n >= 2 and compiler() is not None:
        LaneFunction.make(fn, n, shared, wait=False)


def batched(fn: ca.Function, n: int, shared=(), compile: bool = True, opt: str = OPT, reuse: bool = False):
    """``fn`` on n blocks: inputs as n rows of nonzeros (one row for ``shared``), outputs as
    (n, nnz_out) arrays, new every call or (``reuse``) valid until the next. In lanes
    (:class:`LaneFunction`) where fn is an SX function of instructions the lanes have and n >= 2,
    else CasADi's map (compiled at ``opt``, or on its VM)."""
    lf = LaneFunction.make(fn, n, shared, reuse=reuse) if compile and n >= 2 else None
    return lf if lf is not None else MappedFunction(fn, n, shared, compile, opt, reuse)
