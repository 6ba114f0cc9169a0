"""Compile an export with the system C compiler and load it with cffi (host conformance,
``maglab rig run --engine c``, the benchmark).

The library is built in a private directory as a shared object with ``-O2 -ffp-contract=off``
(no fused multiply-adds: the rounding of maglab's runtime) and opened with cffi's ABI mode;
:class:`HostController` steps it from Python with preallocated buffers.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from maglab.errors import MaglabError, ParameterError

__all__ = ["CFLAGS", "HostController", "build_host", "c_compiler", "compile_many", "compile_shared",
           "library_objects"]

#: Flags of every build of an export (host and targets add their own).
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
          "-Wno-unused-parameter", "-Wno-unused-variable")


def build_flags(export) -> list[str]:
    """:data:`CFLAGS`, without ``-Werror``/``-Wextra`` for the MPC's QP solver sources (OSQP's
    generated solver, DAQP's library: not ours)."""
    if export.kind == "mpc":
        return [f for f in CFLAGS if f not in ("-Werror", "-Wextra")] + ["-Wno-unused-function"]
    return list(CFLAGS)


def library_objects(export, work: Path, compiler: str, flags) -> list[Path]:
    """The cached objects of ``export.library_sources`` (written under ``work``) for
    ``compiler flags`` (:mod:`maglab.export.objcache`)."""
    if not export.library_sources:
        return []
    from maglab.export.objcache import cached_objects

    headers = sorted(p for d in export.include_dirs for p in (work / d).glob("*.h"))
    return cached_objects(compiler, flags, [work / s for s in export.library_sources],
                          headers=headers)


def c_compiler() -> str:
    """The system C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``)."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    raise MaglabError("no C compiler found (set CC, or install gcc)")


def _fresh_library_path(work: Path, name: str) -> Path:
    """``work/lib<name>.so``, or ``lib<name>-2.so``, ... when that name exists: the dynamic
    loader hands back an already loaded library for a path it has seen (the old code, even
    after the file is rebuilt), so every build gets a name of its own."""
    lib = work / f"lib{name}.so"
    k = 1
    while lib.exists():
        k += 1
        lib = work / f"lib{name}-{k}.so"
    return lib


def compile_shared(export, out_dir=None, *, extra_cflags=()) -> Path:
    """Write ``export`` and build ``lib<prefix>.so`` from it; returns the library's path."""
    work = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="maglab-c-"))
    export.write(work)
    lib = _fresh_library_path(work, export.prefix)
    cc = c_compiler()
    flags = [*build_flags(export), *extra_cflags, "-fPIC"]
    flags += [f"-I{work / d}" for d in export.include_dirs] + [f"-I{work}"]
    flags += [f"-D{d}" for d in export.defines]
    objs = library_objects(export, work, cc, flags)
    cmd = [cc, *flags, "-shared", "-o", str(lib)]
    cmd += [str(work / s) for s in export.sources if s not in export.library_sources]
    cmd += [str(o) for o in objs] + ["-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise MaglabError(f"C export: the C compiler failed on {export.prefix}.c:\n"
                          f"{proc.stderr.strip()[:4000]}")
    return lib


class HostController:
    """The compiled export, loaded with cffi: ``init()``, ``step(y, reference) -> u``.

    ``library`` is a path from :func:`compile_shared`; ``export`` the :class:`CExport` it was
    built from (for the sizes and the scalar type).
    """

    def __init__(self, export, library) -> None:
        import cffi

        self.export = export
        T = "float" if export.float32 else "double"
        self.dtype = np.float32 if export.float32 else np.float64
        p = export.prefix
        ffi = cffi.FFI()
        ffi.cdef(export.struct_decl)  # the header's own typedef of NAME_t
        ffi.cdef(f"void {p}_init({p}_t *c); void {p}_step({p}_t *c, const {T} *y, {T} r, "
                 f"{T} *u);")
        self._ffi = ffi
        self._lib = ffi.dlopen(str(library))
        self._init = getattr(self._lib, f"{p}_init")
        self._step = getattr(self._lib, f"{p}_step")
        self._state = ffi.new(f"{p}_t *")
        self.y = np.zeros(export.n_measurements, dtype=self.dtype)
        self._p = export.n_measurements
        self.u = np.zeros(export.n_inputs, dtype=self.dtype)
        self._py = ffi.cast(f"{T} *", ffi.from_buffer(self.y))
        self._pu = ffi.cast(f"{T} *", ffi.from_buffer(self.u))
        self.init()

    def init(self) -> None:
        self._init(self._state)

    def step(self, y, reference: float) -> np.ndarray:
        """One sample; returns the input ``(m,)`` (a view of the output buffer, overwritten by
        the next step). No allocation: ``y`` is copied into a preallocated buffer."""
        try:
            if len(y) != self._p:  # slice assignment alone would broadcast a (1,)
                raise ValueError
            self.y[:] = y
        except (TypeError, ValueError):
            raise ParameterError(f"{self.export.prefix}: y must have {self._p} entries "
                                 f"({', '.join(self.export.measurement_names)}), got "
                                 f"{np.shape(y)}") from None
        self._step(self._state, self._py, reference, self._pu)
        return self.u

    def step_from(self, y, index, reference: float) -> np.ndarray:
        """:meth:`step` on the entries ``index`` (int array, length ``N_MEASUREMENTS``) of a
        larger measurement vector ``y`` (the rig loop's hot path: no checks, no allocation)."""
        np.take(y, index, out=self.y)
        self._step(self._state, self._py, reference, self._pu)
        return self.u

    @property
    def state(self):
        """The ``NAME_t`` state (a cffi pointer: ``state.started = 1`` sets a member)."""
        return self._state

    def field(self, name: str) -> np.ndarray | None:
        """A writable numpy view of the array member ``name`` of the state (e.g. ``xe``, the
        estimate; ``xc``, the controller's states), ``None`` when the export has none."""
        if f" {name}[" not in self.export.struct_decl:
            return None
        return np.frombuffer(self._ffi.buffer(getattr(self._state, name)), dtype=self.dtype)

    def run(self, Y, R) -> np.ndarray:
        """Inputs ``(N, m)`` for measurements ``Y (N, p)`` and references ``R (N,)`` from a
        fresh ``init()``."""
        self.init()
        out = np.empty((len(R), self.u.size))
        for k in range(len(R)):
            out[k] = self.step(Y[k], R[k])
        return out


def compile_many(exports, out_dir=None, *, extra_cflags=()) -> Path:
    """One shared library holding several exports (distinct prefixes, no MPC solver files):
    one compiler run instead of one per design (the conformance tests)."""
    work = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="maglab-c-"))
    sources = []
    for ex in exports:
        if ex.include_dirs:
            raise ParameterError(f"compile_many: {ex.prefix} brings solver files; build it alone")
        ex.write(work)
        sources += [str(work / s) for s in ex.sources]
    lib = _fresh_library_path(work, "maglab_exports")
    cmd = [c_compiler(), *CFLAGS, *extra_cflags, "-fPIC", "-shared", "-o", str(lib),
           f"-I{work}", *sources, "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise MaglabError(f"C export: the C compiler failed:\n{proc.stderr.strip()[:4000]}")
    return lib


def build_host(controller, estimator=None, *, float32: bool = False,
               prefix: str = "maglab_ctrl", work_dir=None) -> HostController:
    """Export, compile and load in one call: the C step of ``controller`` (and ``estimator``)
    ready to run on the host (``maglab rig run --engine c``)."""
    from maglab.export.api import export_c

    ex = export_c(controller, estimator, prefix=prefix, float32=float32)
    return HostController(ex, compile_shared(ex, work_dir))
