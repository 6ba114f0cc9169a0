"""``export_c``: a maglab controller (and estimator) as the C of issue 16.

One ``NAME_step`` does what maglab's runtime does in one sample::

    x_hat = estimator.update(y, u_prev)          (when an estimator is given)
    u     = controller.step(x_hat or y, reference)
    u_prev = u

Which generator writes the controller:

- a controller with a ``linear_form()`` (PID without scheduling, state feedback, LQR
  tracking, LQI, compensator, RST): :mod:`maglab.export.linear` from that very form;
- the gain-scheduled PID: the PID's form with gain-affine entries and a lookup
  (:mod:`maglab.export.scheduled`);
- MPC: around DAQP's C library (the runtime's default QP solver; :mod:`maglab.export.daqp_mpc`,
  ``qp_solver="daqp"``, the default) or OSQP's own code generation (``qp_solver="osqp"``),
  wrapped in the same API (:mod:`maglab.export.mpc`).

The estimator must have a ``linear_form()`` (Luenberger, steady-state Kalman, low pass,
finite difference); the EKF/UKF and the time-varying Kalman filter are not exported.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from maglab.errors import DesignError
from maglab.export.ctext import DOUBLE, FLOAT, c_identifier
from maglab.export.linear import controller_stage, estimator_stage, output_stage
from maglab.export.program import CProgram
from maglab.export.provenance import provenance_lines
from maglab.export.writer import header_text, source_text, struct_declaration

__all__ = ["CExport", "export_c", "measurement_routing"]


@dataclass(frozen=True)
class CExport:
    """The generated files of one export.

    ``files`` maps a relative path to its text (``NAME.h``, ``NAME.c``, and for MPC DAQP's
    C library under ``NAME_daqp/`` or OSQP's generated solver under ``NAME_osqp/``);
    ``sources`` lists the ``.c`` files to compile,
    ``include_dirs`` the extra include directories (relative); ``library_sources`` the
    subset of ``sources`` that does not depend on the design (DAQP's library: its objects
    are cached, :mod:`maglab.export.objcache`); ``kind`` is ``"linear"``,
    ``"scheduled-pid"`` or ``"mpc"``.
    """

    prefix: str
    float32: bool
    kind: str
    n_measurements: int
    n_inputs: int
    Ts: float
    files: dict[str, str]
    sources: tuple[str, ...]
    include_dirs: tuple[str, ...] = ()
    measurement_names: tuple[str, ...] = ()
    defines: tuple[str, ...] = ()
    struct_decl: str = ""
    library_sources: tuple[str, ...] = ()
    info: dict = field(default_factory=dict)

    def write(self, out_dir) -> list[Path]:
        """Write every file under ``out_dir`` (each to a temporary name, then renamed)."""
        out = Path(out_dir)
        written = []
        for rel, text in self.files.items():
            path = out / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(text)
                os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
            written.append(path)
        return written


def _units(model, names, kind):
    units = model.state_units if kind == "state" else model.output_units
    pool = model.state_names if kind == "state" else model.output_names
    return [units[pool.index(n)] if n in pool else "" for n in names]


def measurement_routing(ctrl, est):
    """How ``y`` reaches the controller.

    Returns ``(y_names, y_units, source, index)``: the entries of ``y`` (the estimator's
    outputs, or without an estimator the controller's own measurement: outputs for an
    output-feedback controller, the full state for a state-feedback one), and for the
    controller ``source`` ``"xe"`` (the estimate) or ``"y"`` with the indices it reads.
    Mirrors :func:`maglab.sim.engine._routing`.
    """
    names = tuple(getattr(ctrl, "measurement_names", None) or ctrl.model.state_names)
    needs = ctrl.needs
    if est is None:
        kind = "state" if needs == "state" else "output"
        return names, _units(ctrl.model, names, kind), "y", list(range(len(names)))
    y_names = tuple(est.output_names)
    y_units = _units(est.model, y_names, "output")
    states = tuple(est.state_names)
    if needs == "state" or all(n in states for n in names):
        missing = [n for n in names if n not in states]
        if missing:
            raise DesignError(f"C export: the controller reads {missing[0]!r}, which the "
                              f"estimator does not estimate ({', '.join(states)})")
        return y_names, y_units, "xe", [states.index(n) for n in names]
    missing = [n for n in names if n not in y_names]
    if missing:
        raise DesignError(f"C export: the controller reads {missing[0]!r}, neither estimated nor "
                          f"measured by the estimator ({', '.join(y_names)})")
    return y_names, y_units, "y", [y_names.index(n) for n in names]


def _estimator_initial(est):
    """``(x0, u_prev0)``: the estimate after ``reset()`` and the design's input."""
    from maglab.control.base import operating_offsets

    est.reset()
    x0 = np.asarray(est.x_hat, dtype=float)
    u0 = operating_offsets(est.model)[1]
    return x0, u0


def export_c(controller, estimator=None, *, prefix: str = "maglab_ctrl", float32: bool = False,
             controller_file=None, estimator_file=None, qp_solver: str | None = None
             ) -> CExport:
    """Generate ``NAME.h``/``NAME.c`` for ``controller`` (and ``estimator``).

    Parameters
    ----------
    controller : maglab runtime controller with a period ``Ts``.
    estimator : maglab runtime estimator with a ``linear_form()``, optional.
    prefix : str
        ``NAME``: a C identifier.
    float32 : bool
        ``float`` instead of ``double`` everywhere.
    controller_file, estimator_file : path, optional
        The design files, hashed into the provenance comments.
    qp_solver : str, optional
        MPC only: ``"daqp"`` (default: DAQP's C library, double or float32) or ``"osqp"``
        (OSQP's generated solver, double only). Refused for any other controller.
    """
    prefix = c_identifier(prefix)
    scalar = FLOAT if float32 else DOUBLE
    Ts = getattr(controller, "Ts", None)
    if Ts is None:
        raise DesignError(f"C export: the {getattr(controller, 'method', 'controller')} design "
                          "has no sampling period; design it with Ts")
    if estimator is not None:
        if getattr(estimator, "linear_form", lambda: None)() is None:
            raise DesignError(
                f"C export: the {type(estimator).__name__} is not an affine estimator; export "
                "a Luenberger observer, a steady-state Kalman filter, low-pass or "
                "finite-difference estimator"
            )
        if estimator.Ts is None or not np.isclose(estimator.Ts, Ts, rtol=1e-9, atol=0.0):
            raise DesignError(f"C export: the estimator runs at Ts = {estimator.Ts!r} s, the "
                              f"controller at {Ts!r} s; they must share the period")
    y_names, y_units, source, index = measurement_routing(controller, estimator)
    prog = CProgram(scalar=scalar, n_measurements=len(y_names),
                    n_inputs=int(controller.n_inputs), Ts=float(Ts))
    prog.measurement_doc = [f"y[{i}] = {n} [{u or '-'}]"
                            for i, (n, u) in enumerate(zip(y_names, y_units, strict=True))]
    if estimator is None and controller.needs == "state":
        prog.measurement_doc.append("(the controller reads the full state: no estimator given)")
    prog.provenance = provenance_lines(controller, estimator, controller_file=controller_file,
                                       estimator_file=estimator_file, float32=float32)
    if estimator is not None:
        x0, u_prev0 = _estimator_initial(estimator)
        prog.fields.append(f"{scalar.name} u_prev[{controller.n_inputs}]")
        prog.init += [f"c->u_prev[{q}] = {scalar.lit(u_prev0[q])};"
                      for q in range(controller.n_inputs)]
        xe = estimator_stage(prog, estimator.linear_form(), x0=x0)
        meas = [xe[i] if source == "xe" else f"y[{i}]" for i in index]
    else:
        meas = [f"y[{i}]" for i in index]

    from maglab.export.mpc import DEFAULT_QP_EXPORT_SOLVER, is_mpc, mpc_stage

    if qp_solver is not None and not is_mpc(controller):
        raise DesignError(f"C export: --qp-solver applies to MPC only, not to the "
                          f"{getattr(controller, 'method', type(controller).__name__)} design")

    extra_sources: tuple[str, ...] = ()
    include_dirs: tuple[str, ...] = ()
    defines: tuple[str, ...] = ()
    if is_mpc(controller):
        prog.kind = "mpc"
        extra_sources, include_dirs, defines = mpc_stage(
            prog, controller, meas, prefix=prefix,
            qp_solver=qp_solver or DEFAULT_QP_EXPORT_SOLVER)
    else:
        form = controller.linear_form() if hasattr(controller, "linear_form") else None
        schedule = getattr(controller, "schedule", None)
        if form is not None:
            controller_stage(prog, form, meas)
        elif schedule is not None:
            from maglab.export.scheduled import gain_affine_matrices, schedule_lookup

            prog.kind = "scheduled-pid"
            form, matrices = gain_affine_matrices(controller, scalar)
            variable = meas[0] if controller.variable == "measurement" else "reference"
            schedule_lookup(prog, schedule, variable)
            controller_stage(prog, form, meas, matrices=matrices)
        else:
            raise DesignError(
                f"C export: {type(controller).__name__} ({getattr(controller, 'method', '?')}) "
                "has no linear form, gain schedule or MPC structure to export"
            )
    output_stage(prog, controller.n_inputs, keep_u_prev=estimator is not None)
    files = {f"{prefix}.h": header_text(prog, prefix), f"{prefix}.c": source_text(prog, prefix)}
    files.update(prog.extra_files)
    return CExport(prefix=prefix, float32=float32, kind=prog.kind,
                   n_measurements=prog.n_measurements, n_inputs=prog.n_inputs, Ts=prog.Ts,
                   files=files, sources=(f"{prefix}.c",) + extra_sources,
                   include_dirs=include_dirs, measurement_names=tuple(y_names), defines=defines,
                   library_sources=tuple(x for x in extra_sources if f"{prefix}_daqp/" in x),
                   struct_decl=struct_declaration(prog, prefix),
                   info=({"qp_solver": qp_solver or DEFAULT_QP_EXPORT_SOLVER} if prog.kind == "mpc"
                         else {}) | prog.info)


