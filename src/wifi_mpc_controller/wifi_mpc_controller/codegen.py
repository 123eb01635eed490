"""Compiled CasADi Functions: generated C, built once per problem structure, cached on disk.

A CasADi Function of one dense vector to one dense vector (the RTI tick) is
written out as C (``Function.generate``), compiled with the system C compiler
(``gcc -O2 -shared``) against the QP solver libraries CasADi ships (daqp, hpipm
+ blasfeo), and called through :mod:`ctypes` with buffers allocated once, so a
call costs a copy in, the compiled code, and a copy out: no CasADi virtual
machine and no per-call conversion of arguments.

The shared object is cached under ``$WIFI_NMPC_CACHE_DIR`` (default
``codegen`` in the project's cache root, :func:`wifi_nmpc_common.cache.cache_root`:
``~/.cache/wifi-nmpc/codegen``), keyed by the SHA-256 of the generated source,
the compiler command and the CasADi version: the same problem structure
(horizon, model, obstacles, weights) is compiled once per machine, and any
change to it gives a new key. Writes are atomic (compile to a temporary name,
then rename), so parallel workers may race on one key safely.

Without a C compiler, with ``WIFI_NMPC_CODEGEN=0``, or when the compilation
fails, :func:`compile_vector_function` returns the CasADi Function itself
behind the same interface (:class:`VirtualMachineFunction`): same results,
slower.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_common.cache import cache_root

FloatArray = NDArray[np.float64]

CODEGEN_ENV = "WIFI_NMPC_CODEGEN"
"""Set to ``0`` to skip compilation (the CasADi virtual machine runs the tick)."""
CODEGEN_SUBDIRECTORY = "codegen"
CACHE_ENV = "WIFI_NMPC_CACHE_DIR"
"""Directory of the compiled shared objects (default ``<cache root>/codegen``)."""
COMPILE_FLAGS = ("-O2", "-shared", "-fPIC", "-std=c99")
SOLVER_LIBRARIES: dict[str, tuple[str, ...]] = {"daqp": ("daqp",), "qrqp": ()}
"""The QP solvers whose generated C is used, and the libraries it links. Not hpipm:
CasADi 3.7's generated hpipm code fails here (status != 0 and wrong steps on QPs
its C++ interface solves), so the stage-structured tick runs in the virtual machine.
(Compiling only its linearisation, as ``ca.external`` inside the tick, was measured:
~8 % faster at N = 80, but gcc then needs ~40 s and ~400 MB on the generated source.)"""
_COMPILE_TIMEOUT = 600.0  # [s]


class VectorFunction(Protocol):
    """A map of one dense vector to one dense vector."""

    compiled: bool

    def __call__(self, packed: FloatArray) -> FloatArray:
        """The output for input ``packed``."""


class VirtualMachineFunction:
    """The CasADi Function itself (the fallback without a compiler)."""

    compiled = False

    def __init__(self, function: ca.Function) -> None:
        self.function = function

    def __call__(self, packed: FloatArray) -> FloatArray:
        """Evaluate in CasADi's virtual machine."""
        out: FloatArray = np.asarray(self.function(packed), dtype=float).ravel()
        return out


class CompiledFunction:
    """A generated-C Function loaded with ctypes; buffers and work arrays allocated once.

    The generated code of an embedded QP solver returns an error when the solver's
    status is not "optimal", where CasADi's own interface (``error_on_fail: False``)
    returns the answer; on such a call the ``fallback`` Function (the same Function,
    in the VM) is evaluated instead, so the results are those of the VM in every case.
    """

    compiled = True

    def __init__(
        self,
        library_path: Path,
        name: str,
        size_in: int,
        size_out: int,
        fallback: ca.Function | None = None,
    ) -> None:
        self.library_path = library_path
        self.fallback = fallback
        self.fallback_calls = 0
        """Calls on which the compiled code returned an error (answered by ``fallback``)."""
        self._library = ctypes.CDLL(str(library_path))
        if getattr(self._library, f"{name}_casadi_int_size")() != 8:
            raise OSError(f"{library_path}: casadi_int is not 64-bit")
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(self._library, f"{name}_work")(*[ctypes.byref(s) for s in sizes])
        n_arg, n_res, n_iw, n_w = (max(int(s.value), 1) for s in sizes)
        getattr(self._library, f"{name}_incref")()
        self._mem = int(getattr(self._library, f"{name}_checkout")())
        self._input = np.zeros(size_in)
        self._output = np.zeros(size_out)
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        pointer = ctypes.POINTER(ctypes.c_double)
        self._arg = (pointer * n_arg)()
        self._res = (pointer * n_res)()
        self._arg[0] = self._input.ctypes.data_as(pointer)
        self._res[0] = self._output.ctypes.data_as(pointer)
        entry = getattr(self._library, name)
        entry.restype = ctypes.c_int
        entry.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        self._entry = entry
        self._call_args = (
            ctypes.addressof(self._arg),
            ctypes.addressof(self._res),
            self._iw.ctypes.data,
            self._w.ctypes.data,
            self._mem,
        )

    def __call__(self, packed: FloatArray) -> FloatArray:
        """Copy ``packed`` in, run the compiled code, return a copy of the output."""
        self._input[:] = packed
        if self._entry(*self._call_args) != 0:  # an error (e.g. a QP status not optimal)
            self.fallback_calls += 1
            if self.fallback is None:
                self._output[:] = np.nan
            else:
                return np.asarray(self.fallback(packed), dtype=float).ravel()
        return self._output.copy()


def cache_directory() -> Path:
    """Where compiled shared objects are kept (``$WIFI_NMPC_CACHE_DIR`` or the cache root's)."""
    configured = os.environ.get(CACHE_ENV, "")
    if configured:
        return Path(configured)
    return cache_root() / CODEGEN_SUBDIRECTORY


def compiler() -> str | None:
    """The C compiler used (``$CC`` or gcc/cc on PATH), None if there is none or it is off."""
    if os.environ.get(CODEGEN_ENV, "1").strip() == "0":
        return None
    for candidate in (os.environ.get("CC", ""), "gcc", "cc"):
        if candidate and shutil.which(candidate):
            return candidate
    return None


def _generate_source(function: ca.Function, name: str) -> str:
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    generator.add(function)
    source: str = generator.dump()
    return source


def _build(source: str, target: Path, flags: Sequence[str], link: Sequence[str]) -> bool:
    """Compile ``source`` into ``target`` atomically (``flags`` before it, ``link`` after).

    False when the compiler fails or the cache directory cannot be written.
    """
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as scratch:
            source_path = Path(scratch) / "tick.c"
            source_path.write_text(source)
            partial = Path(scratch) / target.name
            completed = subprocess.run(
                [*flags, str(source_path), "-o", str(partial), *link],
                capture_output=True,
                text=True,
                timeout=_COMPILE_TIMEOUT,
                check=False,
            )
            if completed.returncode != 0 or not partial.exists():
                return False
            os.replace(partial, target)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return True


def shared_object(function: ca.Function, libraries: Sequence[str] = ()) -> Path | None:
    """The compiled shared object of ``function`` (built now or found in the cache).

    None without a compiler, or when generation or compilation fails.
    """
    cc = compiler()
    if cc is None:
        return None
    name = function.name()
    casadi_dir = Path(ca.__file__).resolve().parent
    flags = [cc, *COMPILE_FLAGS, f"-I{casadi_dir / 'include'}"]
    link = [f"-L{casadi_dir}", f"-Wl,-rpath,{casadi_dir}", *(f"-l{lib}" for lib in libraries)]
    try:
        source = _generate_source(function, name)
    except RuntimeError:  # a part of the Function cannot be code-generated
        return None
    digest = hashlib.sha256()
    for part in (source, " ".join(flags + link), str(ca.CasadiMeta.version())):
        digest.update(part.encode())
        digest.update(b"\0")
    target = cache_directory() / f"{name}_{digest.hexdigest()[:24]}.so"
    if not target.exists() and not _build(source, target, flags, link):
        return None
    return target


def compile_vector_function(function: ca.Function, libraries: Sequence[str] = ()) -> VectorFunction:
    """``function`` (one dense vector in, one out) as compiled C called via ctypes, else itself.

    Args:
        function: a CasADi Function with one dense column input and one dense
            column output; its name is the C symbol.
        libraries: libraries of CasADi's directory to link (e.g. ``("daqp",)``).
    """
    target = shared_object(function, libraries)
    if target is None:
        return VirtualMachineFunction(function)
    try:
        size_in, size_out = int(function.size1_in(0)), int(function.size1_out(0))
        return CompiledFunction(target, function.name(), size_in, size_out, fallback=function)
    except (OSError, AttributeError):
        return VirtualMachineFunction(function)
