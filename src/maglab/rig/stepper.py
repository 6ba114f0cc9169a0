"""The per-sample compute of the rig loop behind one abstraction: ``make_step(plant,
controller, estimator) -> Stepper``; ``stepper.step(y, r) -> u`` (the array ``stepper.u``).

The loop talks to a step provider only through this interface (the "engine"; the runtime's
:class:`Stepper` here, the exported C in :mod:`maglab.export.rig_engine`): ``plant``,
``controller`` (the Python design, for its period and gains), ``u`` (m,) the last command,
``x_hat`` (n,) the last estimate, ``kind`` and ``engine`` (names for the sidecar),
``step(y, r)``, ``warm_up(y, r)``, ``reset()``, ``prepare(controller)`` (the slow part of a
change, called off the loop's thread: its result is what ``swap`` takes), ``swap(prepared)``
(bumpless, from the next sample on) and ``close()``. An engine is an object with a ``name``
and ``make(plant, controller, estimator, x0=, u_init=)``; :data:`RUNTIME_ENGINE` is this one.

When the controller and the estimator describe themselves with ``linear_form()``
(:mod:`maglab.linear.forms`, the equations in its docstring) the sample runs in one numba
function over the forms (no Python objects touched, no allocation); otherwise (MPC, EKF, UKF,
scheduled PID) ``estimator.update`` and ``controller.step`` are called from Python. Both give
the same numbers (``tests/test_rig_stepper.py``).

Changes while running (:meth:`Stepper.swap`, :meth:`Stepper.set_reference_offset`) are
bumpless: at the first sample after a change of the controller, the states it integrates (its
``windup`` states, else all of them) are corrected by least squares so that the new controller
gives the command the old one would have given; the command is continuous and the new law takes
over through the integrator.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from maglab.errors import ParameterError
from maglab.linear import equilibrium
from maglab.linear.form_kernels import (
    controller_output,
    controller_update,
    estimate,
    first_sample,
)
from maglab.sim import ClosedLoop

__all__ = ["RUNTIME_ENGINE", "RuntimeEngine", "Stepper", "bumpless_states",
           "check_rig_design", "initial_point", "make_step"]


@njit(cache=True, nogil=True, error_model="numpy")
def _estimate(Ae, Be, Le, ce, xh, xh_tmp, u_prev, y, est_idx):
    """The estimator form's update of ``xh`` from the reading ``y (p,)`` (its ``est_idx``
    outputs): :func:`maglab.linear.form_kernels.estimate`, for the samples run from Python."""
    estimate(Ae, Be, Le, ce, xh, xh_tmp, u_prev, y[None, :], 0, est_idx)


@njit(cache=True, nogil=True, error_model="numpy")
def _form_step(first, y, r, has_est, Ae, Be, Le, ce, xh, xh_tmp, u_prev, est_idx, src,
               meas_idx, w0, Fc, Cc, Dc, u0, u_min, u_max, Ac, Bc, Bs, has_bs, windup, xc,
               xc_tmp, w, v, u):
    """One sample of estimator + controller forms (:mod:`maglab.linear.form_kernels`);
    writes ``u`` (and ``u_prev``); ``has_bs``: ``Bs`` has a nonzero entry."""
    if has_est:
        estimate(Ae, Be, Le, ce, xh, xh_tmp, u_prev, y[None, :], 0, est_idx)
    nw = w.size
    for i in range(nw - 1):
        s = xh[meas_idx[i]] if src == 1 else y[meas_idx[i]]
        w[i] = s - w0[i]
    w[nw - 1] = r - w0[nw - 1]
    if first:
        first_sample(xc, Fc, w)
    controller_output(xc, w, u0, Cc, Dc, u_min, u_max, v, u)
    controller_update(xc, xc_tmp, w, Ac, Bc, Cc, Bs, u0, windup, has_bs, v, u, u_min, u_max)
    for i in range(u.size):
        u_prev[i] = u[i]


#: entries of :func:`_packed_step`'s int header before the arrays' offsets
_HEAD = 8


@njit(cache=True, nogil=True, error_model="numpy")
def _packed_step(first, y, r, ws, iw):
    """:func:`_form_step` on the arrays packed by :meth:`Stepper._bind`: every float array
    a view of ``ws``, every index array a view of ``iw`` (``iw[:8]``: ``n, m, p, nw, nc,
    has_est, src, has_bs``; ``iw[8:58]``: each array's start and end, in the order of
    :data:`_PACKED`). Five arguments instead of thirty: the call touches five
    Python objects, not thirty arrays' headers, which is what the sample pays for when it
    starts with cold caches (the virtual rig, the kernel's network path and the sleep run
    between two samples on the loop's core)."""
    n, m, p, nw, nc = iw[0], iw[1], iw[2], iw[3], iw[4]
    o = iw[_HEAD:_HEAD + 2 * 25]
    Ae = ws[o[0]:o[1]].reshape((n, n))
    Be = ws[o[2]:o[3]].reshape((n, m))
    Le = ws[o[4]:o[5]].reshape((n, p))
    Fc = ws[o[20]:o[21]].reshape((nc, nw))
    Cc = ws[o[22]:o[23]].reshape((m, nc))
    Dc = ws[o[24]:o[25]].reshape((m, nw))
    Ac = ws[o[32]:o[33]].reshape((nc, nc))
    Bc = ws[o[34]:o[35]].reshape((nc, nw))
    Bs = ws[o[36]:o[37]].reshape((nc, m))
    _form_step(first, y, r, iw[5] != 0, Ae, Be, Le, ws[o[6]:o[7]], ws[o[8]:o[9]],
               ws[o[10]:o[11]], ws[o[12]:o[13]], iw[o[14]:o[15]], iw[6], iw[o[16]:o[17]],
               ws[o[18]:o[19]], Fc, Cc, Dc, ws[o[26]:o[27]], ws[o[28]:o[29]], ws[o[30]:o[31]],
               Ac, Bc, Bs, iw[7] != 0, ws[o[38]:o[39]], ws[o[40]:o[41]], ws[o[42]:o[43]],
               ws[o[44]:o[45]], ws[o[46]:o[47]], ws[o[48]:o[49]])


#: The arrays of :func:`_packed_step`, in the order of ``_form_step``'s arguments, with the
#: buffer each lives in (``ws``: float64, ``iw``: int64).
_PACKED = (("Ae", "ws"), ("Be", "ws"), ("Le", "ws"), ("ce", "ws"), ("x_hat", "ws"),
           ("_xh_tmp", "ws"), ("u_prev", "ws"), ("est_idx", "iw"), ("ctrl_idx", "iw"),
           ("w0", "ws"), ("Fc", "ws"), ("Cc", "ws"), ("Dc", "ws"), ("u0", "ws"),
           ("u_min", "ws"), ("u_max", "ws"), ("Ac", "ws"), ("Bc", "ws"), ("Bs", "ws"),
           ("windup", "ws"), ("xc", "ws"), ("_xc_tmp", "ws"), ("_w", "ws"), ("_v", "ws"),
           ("u", "ws"))
#: the Stepper's own arrays among :data:`_PACKED` (state and scratch): after packing they
#: are views of the buffer; the form's matrices are copied in
_OWN = frozenset({"x_hat", "_xh_tmp", "u_prev", "xc", "_xc_tmp", "_w", "_v", "u"})
#: the controller form's arrays among :data:`_PACKED` (copied in)
_FORM = frozenset({"w0", "Fc", "Cc", "Dc", "u0", "u_min", "u_max", "Ac", "Bc", "Bs",
                   "windup"})


def check_rig_design(controller, estimator) -> None:
    """Refuse what no engine can run on a rig: a controller without ``needs``, or one that
    reads the state without an estimator (a rig measures no state)."""
    if getattr(controller, "needs", None) not in ("state", "output"):
        raise ParameterError("make_step: the controller must have needs = state or output")
    if controller.needs == "state" and estimator is None:
        raise ParameterError("make_step: a state-feedback controller needs an estimator on a "
                             "rig (no true state there)")


def initial_point(plant, controller, x0=None, u_init=None) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, u_init)`` of a run's start: the given ones, else the equilibrium of the design
    point (the controller's model's, else the plant's standard design position), as
    ``maglab.sim.simulate`` starts."""
    if x0 is None or u_init is None:
        op = getattr(getattr(controller, "model", None), "op", None)
        if op is None:
            from maglab.experiments.designs import recipe_for

            op = equilibrium(plant, position=recipe_for(plant).position)
        x0 = op.x if x0 is None else x0
        u_init = op.u if u_init is None else u_init
    return np.array(x0, dtype=float), np.array(u_init, dtype=float)


def bumpless_states(form, xc, w, target, *, first: bool) -> np.ndarray:
    """The controller states ``xc`` (nc,) corrected so that ``form`` gives the command
    ``target`` (m,) at the measurement-and-reference offsets ``w`` (nw,) = ``[meas; r] - w0``
    (least squares over the integrated (``windup``) states, else over all of them); with
    ``first`` the first-sample ``Fc w`` is applied first (module docstring)."""
    trial = np.array(xc, dtype=float)
    if first:
        trial += form.Fc @ w
    v = form.u0 + form.Cc @ trial + form.Dc @ w
    cols = np.flatnonzero(form.windup) if form.windup.any() else np.arange(trial.size)
    if cols.size:
        trial[cols] += np.linalg.lstsq(form.Cc[:, cols], target - v, rcond=None)[0]
    return trial


class Stepper:
    """Estimator + controller of one run, sample by sample (the runtime engine).

    Attributes: ``u`` (m,) the last command; ``x_hat`` (n,) the last estimate (NaN without an
    estimator); ``compiled`` whether the forms run in numba; ``offset`` added to the
    reference (set by :meth:`set_reference`).
    """

    def __init__(self, plant, controller, estimator, *, x0=None, u_init=None) -> None:
        from maglab.sim.engine import _routing

        check_rig_design(controller, estimator)
        self.plant = plant
        est_idx, src, ctrl_idx = _routing(plant, ClosedLoop(controller=controller,
                                                            estimator=estimator))
        self.src = int(src)
        self.est_idx = np.ascontiguousarray(
            np.arange(len(plant.outputs)) if est_idx is None else est_idx, dtype=np.int64)
        self.ctrl_idx = np.ascontiguousarray(ctrl_idx, dtype=np.int64)
        n, m = len(plant.states), len(plant.inputs)
        self.n, self.m = n, m
        self.u = np.zeros(m)
        self.u_prev = np.zeros(m)
        self.x_hat = np.full(n, np.nan)
        self._xh_tmp = np.zeros(n)
        self._v = np.zeros(m)
        self._x0 = x0
        self._u_init = u_init
        self.estimator = estimator
        self._set_estimator(estimator)
        self._set_controller(controller)
        self._pending_bump = False
        self.reset()

    # ------------------------------------------------------------- components
    def _set_estimator(self, est) -> None:
        form = est.linear_form() if est is not None else None
        self.has_est = est is not None
        n, m, p = self.n, self.m, self.est_idx.size
        if form is not None:
            self.Ae, self.Be, self.Le, self.ce = form.Ae, form.Be, form.Le, form.ce
        else:
            self.Ae, self.Be = np.zeros((n, n)), np.zeros((n, m))
            self.Le, self.ce = np.zeros((n, p)), np.zeros(n)
        self.est_form = form

    def _set_controller(self, ctrl) -> None:
        self.controller = ctrl
        form = ctrl.linear_form() if hasattr(ctrl, "linear_form") else None
        self.ctrl_form = form
        if form is not None:
            self.nw = form.Dc.shape[1]
            self.xc = form.xc0.copy()
            self._xc_tmp = np.zeros_like(self.xc)
            self._w = np.zeros(self.nw)
        self.compiled = form is not None and (self.est_form is not None or not self.has_est)
        self.kind = "compiled" if self.compiled else "python"
        self._bind()

    def _bind(self) -> None:
        """Pack the compiled step's arrays into one float64 and one int64 buffer
        (:func:`_packed_step`), built once per design (no lookups per sample). The stepper's
        own arrays (``x_hat``, ``u``, ``u_prev``, ``xc`` and the scratch) become views of the
        float buffer, their values kept."""
        f = self.ctrl_form
        if f is None or not self.compiled:
            self._packed = None
            return
        arrays = []
        for name, buf in _PACKED:
            a = getattr(f, name) if name in _FORM else getattr(self, name)
            arrays.append((name, buf, np.ravel(np.asarray(a, dtype=np.int64 if buf == "iw"
                                                          else np.float64))))
        head = _HEAD + 2 * len(_PACKED)
        sizes = {"ws": 0, "iw": head}
        offsets = []
        for _, buf, a in arrays:
            offsets += [sizes[buf], sizes[buf] + a.size]
            sizes[buf] += a.size
        ws = np.empty(sizes["ws"])
        iw = np.empty(sizes["iw"], dtype=np.int64)
        # the header, with whether Bs has a nonzero entry (once per design, not per sample)
        iw[:_HEAD] = (self.n, self.m, self.est_idx.size, self.nw, self.xc.size,
                      int(self.has_est), self.src, int(np.any(np.asarray(f.Bs) != 0.0)))
        iw[_HEAD:head] = offsets
        for (name, buf, a), lo in zip(arrays, offsets[::2], strict=True):
            (ws if buf == "ws" else iw)[lo:lo + a.size] = a
            if name in _OWN:
                setattr(self, name, ws[lo:lo + a.size])
        self._packed = (ws, iw)

    def reset(self) -> None:
        """Initial state: the estimate at the equilibrium of the design point (or ``x0``), the
        previous input its equilibrium input (as ``maglab.sim.simulate`` starts)."""
        ctrl = self.controller
        x0, u_init = initial_point(self.plant, ctrl, self._x0, self._u_init)
        self.u_prev[:] = u_init
        self.u[:] = u_init
        ctrl.reset()
        if self.estimator is not None:
            self.estimator.reset(np.array(x0, dtype=float))
            self.x_hat[:] = x0
        if self.ctrl_form is not None:
            self.xc[:] = self.ctrl_form.xc0
        self.first = True

    def warm_up(self, y, r: float, *, repeats: int = 3) -> None:
        """Compile (or load) the numba step and touch every code path before the run, then
        :meth:`reset`: the first real sample must not pay for the JIT."""
        y = np.ascontiguousarray(y, dtype=float)
        for _ in range(repeats):
            self.step(y, r)
        self.reset()

    # ------------------------------------------------------------------- step
    def step(self, y: np.ndarray, r: float) -> np.ndarray:
        """The command ``u`` (m,) for the measurement ``y`` (p,) and reference ``r`` [m]."""
        if self._pending_bump:
            return self._bumpless_step(y, r)
        if self._packed is not None:
            _packed_step(self.first, y, r, *self._packed)
        else:
            self._python_step(y, r)
        self.first = False
        return self.u

    def _python_step(self, y, r) -> None:
        if self.has_est:
            if self.est_form is not None:
                _estimate(self.Ae, self.Be, self.Le, self.ce, self.x_hat, self._xh_tmp,
                          self.u_prev, y, self.est_idx)
            else:
                self.x_hat[:] = self.estimator.update(y[self.est_idx], self.u_prev)
        meas = (self.x_hat if self.src == 1 else y)[self.ctrl_idx]
        if self.ctrl_form is not None:
            self._form_output(self.ctrl_form, self.xc, meas, r, self.first, advance=True)
        else:
            self.u[:] = self.controller.step(meas, r)
        self.u_prev[:] = self.u

    def _form_output(self, f, xc, meas, r, first, *, advance: bool) -> np.ndarray:
        """Python evaluation of a controller form (the change samples only)."""
        w = np.concatenate([meas, [r]]) - f.w0
        if first:
            xc += f.Fc @ w
        v = f.u0 + f.Cc @ xc + f.Dc @ w
        u = np.clip(v, f.u_min, f.u_max)
        if advance:
            inc = f.Bc @ w
            for i in np.flatnonzero(f.windup):
                for q in range(u.size):
                    push = f.Cc[q, i] * inc[i]
                    if (v[q] > f.u_max[q] and push > 0) or (v[q] < f.u_min[q] and push < 0):
                        inc[i] = 0.0
            xc[:] = f.Ac @ xc + inc + f.Bs @ (u - f.u0)
            self.u[:] = u
        return u

    # ----------------------------------------------------------------- changes
    #: the engine's name (the sidecar's ``design.engine``)
    engine = "runtime"

    def prepare(self, controller):
        """Nothing to build ahead: the runtime takes the controller object itself."""
        return controller

    def close(self) -> None:
        """Nothing to release."""

    def swap(self, controller) -> None:
        """Use ``controller`` from the next sample on, bumplessly (module docstring)."""
        if controller.needs == "state" and not self.has_est:
            raise ParameterError("the new controller needs the state; this run has no estimator")
        self._old = (self.controller, self.ctrl_form, self.xc.copy() if self.ctrl_form
                     is not None else None)
        self._set_controller(controller)
        from maglab.sim.engine import _routing

        _, src, ctrl_idx = _routing(self.plant, ClosedLoop(controller=controller,
                                                           estimator=self.estimator))
        self._old_route = (self.src, self.ctrl_idx)
        self.src, self.ctrl_idx = int(src), np.ascontiguousarray(ctrl_idx, dtype=np.int64)
        self._bump_first = True
        if self.ctrl_form is None:
            controller.reset()
        else:
            old_form = self._old[1]
            if old_form is not None and old_form.xc0.shape == self.ctrl_form.xc0.shape and \
                    np.array_equal(old_form.Ac.shape, self.ctrl_form.Ac.shape):
                self.xc[:] = self._old[2]  # same structure (new gains): keep the states
                self._bump_first = False
        self._bind()
        self._pending_bump = True

    def _bumpless_step(self, y, r) -> np.ndarray:
        """The first sample after a change: the command the old law would give, reached by
        the new law through a least-squares correction of its integrated states."""
        self._pending_bump = False
        if self.has_est:
            if self.est_form is not None:
                _estimate(self.Ae, self.Be, self.Le, self.ce, self.x_hat, self._xh_tmp,
                          self.u_prev, y, self.est_idx)
            else:
                self.x_hat[:] = self.estimator.update(y[self.est_idx], self.u_prev)
        f = self.ctrl_form
        if f is None:  # no form to correct: the new controller starts from its reset state
            meas = (self.x_hat if self.src == 1 else y)[self.ctrl_idx]
            self.u[:] = self.controller.step(meas, r)
        else:
            meas = (self.x_hat if self.src == 1 else y)[self.ctrl_idx]
            w = np.concatenate([meas, [r]]) - f.w0
            # the command being held, reached by the new law
            self.xc[:] = bumpless_states(f, self.xc, w, self.u_prev, first=self._bump_first)
            self._form_output(f, self.xc, meas, r, False, advance=True)
        self.u_prev[:] = self.u
        self.first = False
        return self.u


def make_step(plant, controller, estimator, **kwargs) -> Stepper:
    """The per-sample compute of ``controller`` with ``estimator`` on ``plant``'s signals."""
    return Stepper(plant, controller, estimator, **kwargs)


class RuntimeEngine:
    """maglab's own step (numba over the linear forms, Python for the rest): the default."""

    name = "runtime"

    def make(self, plant, controller, estimator, *, x0=None, u_init=None) -> Stepper:
        return Stepper(plant, controller, estimator, x0=x0, u_init=u_init)


RUNTIME_ENGINE = RuntimeEngine()
