"""The rig loop's C engine (``maglab rig run --engine c``): the design exported to C
(:func:`maglab.export.api.export_c`), compiled with the system C compiler and loaded with cffi
(:mod:`maglab.export.host`), behind the loop's step interface (:mod:`maglab.rig.stepper`).

One loop runs either engine: :func:`rig_engine` gives the runtime's (``"runtime"``) or this
one (``"c"``); ``run_on_rig(..., engine=)`` asks it for the step. The C step is what a
microcontroller would run (the same ``NAME_step``); the loop around it (I/O, deadlines,
safety, recording, the control endpoint) is the same.

Starting state: ``NAME_init`` and then the estimate and the previous input set to the run's
start (``x0``, ``u_init``), as the runtime's :meth:`~maglab.rig.stepper.Stepper.reset`.

Online changes (gains, another design, a redesign): the new design is exported and compiled
into a library of its own (a new prefix, so an MPC's static DAQP workspace is its own) by
:meth:`CStepper.prepare` in a build worker, a child process (:mod:`maglab.rig.worker`: in
the loop's process a builder thread preempted while it held the interpreter lock kept the loop
waiting, and the ball was lost); the builder thread waits for it and loads the built library
at a real-time priority below the loop's (:func:`~maglab.rig.realtime.loading_priority`), and
the loop then swaps the loaded step in. The worker starts with the engine and builds the
run's start design (its first job warms it: imports, the compiler, DAQP's objects), so that
the first change does not wait for it. A design that cannot be pickled to the worker is
exported and compiled on the builder thread at the ordinary policy (an MPC pickles: its QP
solver is set up again on unpickling). The swap is bumpless as the runtime's: the estimate
and the previous input carry over; for a controller with a linear form the new states are
corrected by :func:`~maglab.rig.stepper.bumpless_states` (written into the new ``xc``) so that
its first command is the held one; an MPC or a gain-scheduled PID starts from its ``init``,
as the runtime resets them. A design the export cannot write (EKF/UKF, a design without a
period) is refused with the export's one-line reason, at the start or at the change.
"""

from __future__ import annotations

import itertools
import shutil
import tempfile
from pathlib import Path

import numpy as np

from maglab.errors import DesignError, ParameterError
from maglab.export.api import export_c, measurement_routing
from maglab.export.host import HostController, compile_shared
from maglab.rig.realtime import loading_priority, loop_cpu, ordinary_priority
from maglab.rig.stepper import (
    RUNTIME_ENGINE,
    bumpless_states,
    check_rig_design,
    initial_point,
)
from maglab.rig.worker import BuildWorker, NotSendable

__all__ = ["C_ENGINE", "CEngine", "CStepper", "ENGINE_NAMES", "rig_engine"]

#: The engines of ``maglab rig run --engine``.
ENGINE_NAMES = ("runtime", "c")


def build_library(output_names, controller, estimator, *, prefix: str, work: Path):
    """Export ``controller`` (+ ``estimator``) and compile it in ``work``: ``(export,
    library path)`` (the slow part of a change; the build worker's job)."""
    ex = export_c(controller, estimator, prefix=prefix)
    missing = [n for n in ex.measurement_names if n not in output_names]
    if missing:
        raise DesignError(f"--engine c: the export reads {missing[0]!r}, which the rig does "
                          f"not measure ({', '.join(output_names)})")
    return ex, compile_shared(ex, work)


class _Module:
    """One compiled export of ``controller`` (+ the run's estimator), loaded."""

    def __init__(self, plant, controller, estimator, ex, library) -> None:
        outputs = [s.name for s in plant.outputs]
        self.host = HostController(ex, library)
        self.controller = controller
        self.kind = ex.kind
        self.y_index = np.array([outputs.index(n) for n in ex.measurement_names],
                                dtype=np.intp)
        self.form = controller.linear_form() if ex.kind == "linear" else None
        _, _, source, index = measurement_routing(controller, estimator)
        self.from_estimate = source == "xe"
        self.ctrl_index = np.array(index, dtype=np.intp)
        self.xe = self.host.field("xe")
        self.u_prev = self.host.field("u_prev")
        self.xc = self.host.field("xc")
        self.has_started = "started;" in ex.struct_decl


class CStepper:
    """The exported C of ``controller`` (and ``estimator``) as the loop's step (the
    interface of :mod:`maglab.rig.stepper`). ``kind`` is ``c-linear``, ``c-mpc`` or
    ``c-scheduled-pid``; ``work_dir`` holds the generated sources and libraries (a private
    temporary folder by default, removed by :meth:`close`)."""

    engine = "c"

    def __init__(self, plant, controller, estimator, *, x0=None, u_init=None,
                 work_dir=None, worker: BuildWorker | None = None) -> None:
        check_rig_design(controller, estimator)
        self._worker = worker  # the build worker (the start's and the changes' builds)
        self.plant = plant
        self.estimator = estimator
        self._est_form = getattr(estimator, "linear_form", lambda: None)()
        n, m = len(plant.states), len(plant.inputs)
        self.u = np.zeros(m)
        self._no_estimate = np.full(n, np.nan)
        self._own_work = work_dir is None
        self._work = Path(tempfile.mkdtemp(prefix="maglab-rig-c-") if work_dir is None
                          else work_dir)
        self._serial = itertools.count(1)
        self._start = initial_point(plant, controller, x0, u_init)
        self._pending = None
        states = tuple(s.name for s in plant.states)
        if estimator is not None and tuple(estimator.state_names) != states:
            raise ParameterError(f"--engine c: the estimator's states "
                                 f"({', '.join(estimator.state_names)}) are not the plant's "
                                 f"({', '.join(states)})")
        try:  # the start is built by the worker when there is one (no loop is running yet):
            # its first job warms it (imports, the compiler, DAQP's objects), so that the run's
            # first change does not wait for that
            self._use(self._load(controller, *self._build(controller,
                                                          here=self._worker is None)))
        except BaseException:
            self.close()
            raise
        self.reset()

    # ------------------------------------------------------------ the module
    def prepare(self, controller) -> _Module:
        """Export and compile ``controller`` with the run's estimator in the build worker
        (seconds for an MPC: the first build compiles DAQP's library, later ones reuse its
        cached objects), then load it: the slow part of a change, called on a builder thread
        (module docstring)."""
        check_rig_design(controller, self.estimator)
        return self._load(controller, *self._build(controller))

    def _build(self, controller, *, here: bool = False):
        prefix = f"maglab_rig{next(self._serial)}"
        args = ([s.name for s in self.plant.outputs], controller, self.estimator)
        kwargs = {"prefix": prefix, "work": self._work / prefix}
        if not here:
            if self._worker is None:
                self._worker = BuildWorker(preload=(__name__,), avoid_cpu=loop_cpu())
            try:
                return self._worker.call(build_library, *args, **kwargs)
            except NotSendable:
                pass  # built on this thread below (module docstring)
        with ordinary_priority():
            return build_library(*args, **kwargs)

    def _load(self, controller, ex, library) -> _Module:
        with loading_priority():
            return _Module(self.plant, controller, self.estimator, ex, library)

    def _use(self, mod: _Module) -> None:
        self._mod = mod
        self.controller = mod.controller
        self.kind = f"c-{mod.kind}"
        self.x_hat = mod.xe if mod.xe is not None else self._no_estimate
        self._host = mod.host
        self._index = mod.y_index
        host = mod.host
        ffi = host._ffi
        # the hot path (step): one cffi call on pointers made once, the command written into
        # self.u itself; the measurement read in place when the export takes the rig's
        # measurements as they come (float64, in order), else gathered into host.y
        self._call, self._cstate = host._step, host.state
        self._direct = host.dtype == np.float64 and np.array_equal(
            mod.y_index, np.arange(len(self.plant.outputs)))
        self._pu = ffi.cast("double *", ffi.from_buffer(self.u)) if \
            host.dtype == np.float64 else None
        self._y_obj = self._py = None

    def reset(self) -> None:
        """``NAME_init``, then the estimate at ``x0`` and the previous input ``u_init``."""
        x0, u_init = self._start
        mod = self._mod
        mod.host.init()
        if mod.xe is not None:
            mod.xe[:] = x0
        if mod.u_prev is not None:
            mod.u_prev[:] = u_init
        self.u[:] = u_init

    def warm_up(self, y, r: float, *, repeats: int = 3) -> None:
        """Touch the loaded step before the run (page faults, caches), then :meth:`reset`."""
        y = np.ascontiguousarray(y, dtype=float)
        for _ in range(repeats):
            self.step(y, r)
        self.reset()

    # ------------------------------------------------------------------ step
    def step(self, y: np.ndarray, r: float) -> np.ndarray:
        """The command ``u`` (m,) for the rig's measurement ``y`` (p,) and reference ``r``."""
        if self._pending is not None:
            self._switch(y, r)
        if y is not self._y_obj:  # a new measurement array (the rig's is the same each sample)
            self._bind_measurement(y)
        if self._py is None:
            self.u[:] = self._host.step_from(y, self._index, r)
        else:
            self._call(self._cstate, self._py, r, self._pu)
        return self.u

    def _bind_measurement(self, y) -> None:
        """The pointer the step reads ``y`` through (kept with ``y``, which the rig's reading
        updates in place), or ``None``: gathered by ``step_from`` (a reordering export, float32,
        an array that is not contiguous float64)."""
        self._y_obj, self._py = y, None
        if (self._direct and self._pu is not None and isinstance(y, np.ndarray)
                and y.dtype == np.float64 and y.flags.c_contiguous
                and y.shape == self._index.shape):
            ffi = self._host._ffi
            self._py = ffi.cast("double *", ffi.from_buffer(y))

    # --------------------------------------------------------------- changes
    def swap(self, prepared) -> None:
        """Use ``prepared`` (from :meth:`prepare`; a controller is prepared here, on the
        caller's thread) from the next sample on, bumplessly (module docstring)."""
        if not isinstance(prepared, _Module):
            prepared = self.prepare(prepared)
        self._pending = prepared

    def _switch(self, y, r) -> None:
        new, old = self._pending, self._mod
        self._pending = None
        new.host.init()
        for name in ("xe", "u_prev"):
            a, b = getattr(old, name), getattr(new, name)
            if a is not None and b is not None:
                b[:] = a
        f = new.form
        if f is not None and new.xc is not None:
            same = old.form is not None and old.form.xc0.shape == f.xc0.shape and \
                old.form.Ac.shape == f.Ac.shape
            if same:  # new gains, same structure: keep the states
                new.xc[:] = old.xc
            y_sel = np.asarray(y, dtype=float)[new.y_index]
            if new.from_estimate:  # this sample's estimate, as NAME_step will compute it
                e = self._est_form
                src = e.Ae @ new.xe + e.Be @ new.u_prev + e.Le @ y_sel + e.ce
            else:
                src = y_sel
            w = np.concatenate([src[new.ctrl_index], [r]]) - f.w0
            new.xc[:] = bumpless_states(f, new.xc, w, self.u, first=not same)
            if new.has_started:
                new.host.state.started = 1  # Fc w is in the corrected states
        self._use(new)

    def close(self) -> None:
        """Stop the build worker; remove the generated sources and libraries (the loaded ones
        stay mapped)."""
        if self._worker is not None:
            self._worker.close()
            self._worker = None
        if self._own_work:
            shutil.rmtree(self._work, ignore_errors=True)


class CEngine:
    """The engine ``"c"``: :class:`CStepper`."""

    name = "c"

    def make(self, plant, controller, estimator, *, x0=None, u_init=None) -> CStepper:
        """The C step of a run; its build worker starts now (before the loop pins its core
        and takes the real-time policy) and builds the start: the run starts with the worker
        warm, and its first change waits only for its own build."""
        worker = BuildWorker(preload=(__name__,), avoid_cpu=loop_cpu())
        try:
            return CStepper(plant, controller, estimator, x0=x0, u_init=u_init, worker=worker)
        except BaseException:
            worker.close()
            raise


C_ENGINE = CEngine()


def rig_engine(name: str):
    """The step engine of ``maglab rig run --engine NAME``: ``runtime`` (maglab's own step:
    numba over the linear forms, Python for MPC/EKF/UKF/scheduled PID) or ``c`` (the design
    exported to C and compiled)."""
    engines = {"runtime": RUNTIME_ENGINE, "c": C_ENGINE}
    if name not in engines:
        raise ParameterError(f"--engine must be one of {', '.join(ENGINE_NAMES)}, got {name!r}")
    return engines[name]
