"""MPC in the export's API, around one of two QP solvers: DAQP's C library (the default,
:mod:`maglab.export.daqp_mpc`: the runtime's own QP solver and QP, so the commands are the
runtime's to 1e-9 and float32 exports) or OSQP's own code generation (``qp_solver="osqp"``,
``osqp.OSQP.codegen``, osqp 1.x; double only).

:class:`maglab.control.mpc.MpcController` sets its QP up once (the matrices never change)
and per sample only evaluates affine maps of the measurement, the disturbance estimate and
the reference, hands the QP's vectors to its solver and applies the first move. The export
does the same; :func:`mpc_stage` writes the controller's logic around the solver's part::

    d  <- d + gain (dx - A dx_prev - B du_prev - d)       (offset-free disturbance estimate)
    t   = Mr r - Md d                                       (steady-state target [x_s; u_s])
    the QP's vectors from dx, d, r; solve; du = Su w[iu:iu+m] if solved,
    else K_terminal (x_s - dx)                              (the LQ fallback)
    u = clip(u_op + u_s + du)

OSQP (``qp_solver="osqp"``): OSQP generates its solver with the controller's own settings
and data (embedded mode 2, ``parameters="matrices"``, so that ``init`` can put the step size
``rho`` back as ``reset()`` does, and adaptive ``rho`` stays on as in Python); the vectors
are ``l, u = l0 + off, u0 + off``, ``q = q0 + Wqx dx + Wqd d + wqr r``, ``off = Wx dx + Wd d
+ wr r``. A controller that runs another QP solver (DAQP, proxsuite) is exported through an
OSQP solver set up here on its very QP (same matrices and bound templates, maglab's OSQP
settings); its commands then agree with the Python runtime to OSQP's tolerance.

Limits of the OSQP route, by OSQP's design: the generated workspace is one static
``OSQPSolver`` per prefix (one MPC instance per prefix), and it needs ``<math.h>``. The
solver's iterates depend on rounding, so the commands agree with the Python runtime to the
solver's tolerance, not to 1e-12 (tested). Double only: OSQP's float32 codegen
(``use_float``) does not converge to the tolerance on the controller's QP. The dual residual
``P x + q + A'y`` is a cancellation of terms of ~1.4e3 (median step of the inteco-rig MPC +
KF run; up to 2.4e6), so float32 rounding alone puts a floor of ~1.6e-4 under it, above
``eps_abs = 1e-4``. Measured (600 samples, against the Python runtime): N = 100, Nc = 10:
577 of 600 solves end at ``max_iter`` (the LQ fallback, 0.25 of the command range off); the
best settings tried (``eps_abs`` 1e-3, ``max_iter`` 4000, the QP vectors from the scaled maps
``G v`` instead of the folded ``Wx``) still leave 117 at ``max_iter`` and the solved ones
3.1e-4 of the range off; ``scaled_termination`` stops at worse points (4.8e-3 in double).
N = 20: 76 of 600 unsolved, 1.2e-4 of the range (criterion 1e-4), no setting tried below
it. The refusal names this.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from maglab.errors import DesignError

__all__ = ["DEFAULT_QP_EXPORT_SOLVER", "QP_EXPORT_SOLVERS", "is_mpc", "mpc_stage"]

_NEEDED = ("_A", "_B", "_x_op", "_u_op", "_y_op", "_Md", "_Mr", "_Wx", "_Wd", "_wr", "_Wqx",
           "_Wqd", "_wqr", "_q0", "_l0", "_u0", "_iu", "_Su", "_qp", "K_terminal", "u_min",
           "u_max", "offset_free", "disturbance_gain")

#: OSQP settings of a solver set up here, for a controller that runs another QP solver
#: (maglab's MPC defaults: tolerances in the scaled QP, no relative tolerance, no polishing)
_OSQP_SETTINGS = {"verbose": False, "eps_abs": 1e-4, "eps_rel": 0.0, "polishing": False,
                  "check_termination": 5, "max_iter": 1000, "warm_starting": True}


def _osqp_solver(ctrl):
    """``(solver, rho0, settings, note)``: the controller's own OSQP object when it runs
    OSQP, else an OSQP solver set up here on the controller's very QP (its matrices and
    bound templates), whose generated code the export wraps."""
    backend = getattr(ctrl, "_backend", None)
    if backend is not None and hasattr(backend, "_solver") and hasattr(backend, "_rho0") \
            and type(backend).__name__ == "OsqpBackend":
        return backend._solver, float(backend._rho0), dict(backend.settings), "its own"
    if backend is None and hasattr(ctrl, "_solver") and hasattr(ctrl, "_rho0"):
        return ctrl._solver, float(ctrl._rho0), dict(ctrl.osqp_settings), "its own"
    import osqp

    qp = ctrl._qp
    solver = osqp.OSQP()
    solver.setup(qp.H, np.array(qp.q0), qp.Acon, np.asarray(ctrl._l0), np.asarray(ctrl._u0),
                 **_OSQP_SETTINGS)
    name = getattr(ctrl, "solver", "another solver")
    return solver, 0.1, dict(_OSQP_SETTINGS), f"set up for the export (the controller runs {name})"


def is_mpc(ctrl) -> bool:
    return type(ctrl).__name__ == "MpcController"


def _array(prog, name, a):
    s, T = prog.scalar, prog.scalar.name
    a = np.atleast_1d(np.asarray(a, dtype=float))
    flat = ", ".join(s.lit(v) for v in a.ravel())
    dims = "".join(f"[{d}]" for d in a.shape)
    prog.constants.append(f"static const {T} {name}{dims} = {{{flat}}};" if a.ndim == 1 else
                          f"static const {T} {name}{dims} = {{{_nested(s, a)}}};")


def _nested(s, a):
    return ", ".join("{" + ", ".join(s.lit(v) for v in row) + "}" for row in a)


def _codegen(solver, prefix: str, float32: bool) -> dict[str, str]:
    work = Path(tempfile.mkdtemp(prefix="maglab-osqp-"))
    try:
        solver.codegen(str(work / "g"), parameters="matrices", extension_name=None,
                             prefix=f"{prefix}_osqp_", force_rewrite=True, use_float=float32)
        out = {}
        for path in sorted((work / "g").rglob("*")):
            if path.is_file() and path.suffix in (".c", ".h") and path.name != "emosqp.c":
                out[f"{prefix}_osqp/{path.relative_to(work / 'g')}"] = path.read_text()
        return out
    finally:
        shutil.rmtree(work, ignore_errors=True)


#: The QP solvers an MPC exports through (``maglab export c --qp-solver``).
QP_EXPORT_SOLVERS = ("daqp", "osqp")
#: The default: DAQP meets the runtime to 1e-9 in double and exports float32 (README).
DEFAULT_QP_EXPORT_SOLVER = "daqp"


def mpc_stage(prog, ctrl, meas, *, prefix, qp_solver: str = DEFAULT_QP_EXPORT_SOLVER):
    """Add the MPC step to ``prog`` around the QP solver ``qp_solver`` (``"daqp"``: DAQP's C
    library, :mod:`maglab.export.daqp_mpc`; ``"osqp"``: OSQP's generated solver); returns
    ``(extra_sources, include_dirs, defines)``."""
    if qp_solver not in QP_EXPORT_SOLVERS:
        raise DesignError(f"C export of MPC: --qp-solver must be one of "
                          f"{', '.join(QP_EXPORT_SOLVERS)}, got {qp_solver!r}")
    missing = [a for a in _NEEDED if not hasattr(ctrl, a)]
    if missing:
        raise DesignError(f"C export of MPC: the MpcController lacks {missing[0]!r} (its "
                          "internals changed; update maglab.export.mpc)")
    if qp_solver == "osqp":
        if prog.scalar.is_float:
            raise DesignError(
                "C export of MPC: --float32 with --qp-solver osqp is refused: OSQP's "
                "single-precision codegen cannot reach the tolerance on this QP: its dual "
                "residual P x + q + A'y cancels terms ~1.4e3 (up to 2.4e6), so float32 "
                "rounding alone floors it near 1.6e-4 > eps_abs = 1e-4 (measured on the "
                "inteco-rig MPC + KF, N = 100: 577 of 600 solves end at max_iter; N = 20: 76 "
                "of 600 unsolved, commands 1.2e-4 of the range off; with eps_abs 1e-3 and "
                "4000 iterations 3.1e-4 at best); use --qp-solver daqp (the default)"
            )
        solver_init, solver_body, out = _osqp_part(prog, ctrl, prefix)
    else:
        from maglab.export.daqp_mpc import daqp_part

        solver_init, solver_body, out = daqp_part(prog, ctrl, prefix)
    s, T = prog.scalar, prog.scalar.name
    A, B = np.asarray(ctrl._A), np.asarray(ctrl._B)
    n, m = B.shape
    y_op = float(np.atleast_1d(ctrl._y_op)[0])
    for name, a in (("mpc_A", A), ("mpc_B", B), ("mpc_x_op", ctrl._x_op),
                    ("mpc_u_op", ctrl._u_op), ("mpc_Md", ctrl._Md), ("mpc_Mr", ctrl._Mr),
                    ("mpc_K", ctrl.K_terminal)):
        _array(prog, name, a)
    prog.fields += [f"{T} d[{n}]", f"{T} dx_prev[{n}]", f"{T} du_prev[{m}]",
                    "unsigned char has_prev"]
    prog.init += [
        f"for (int i = 0; i < {n}; ++i) {{ c->d[i] = {s.lit(0.0)}; c->dx_prev[i] = "
        f"{s.lit(0.0)}; }}",
        f"for (int q = 0; q < {m}; ++q) c->du_prev[q] = {s.lit(0.0)};",
        "c->has_prev = 0u;",
    ] + solver_init
    lo, hi = np.asarray(ctrl.u_min, dtype=float), np.asarray(ctrl.u_max, dtype=float)
    st = prog.step
    st.append(f"/* MPC (maglab.control.mpc.MpcController.step) on {qp_solver.upper()} */")
    st.append(f"{T} dx[{n}];")
    for i in range(n):
        st.append(f"dx[{i}] = {meas[i]} - mpc_x_op[{i}];")
    st.append(f"const {T} r = reference - {s.lit(y_op)};")
    st.append("int ok = isfinite(r);")
    st.append(f"for (int i = 0; i < {n}; ++i) ok = ok && isfinite(dx[i]);")
    st.append(f"{T} t[{n + m}];")
    st.append(f"{T} uu[{m}];")
    gain = s.lit(ctrl.disturbance_gain)
    if ctrl.offset_free == "disturbance":
        st += [
            "if (ok && c->has_prev) {  /* one-step prediction error -> disturbance */",
            f"    for (int i = 0; i < {n}; ++i) {{",
            f"        {T} e = dx[i];",
            f"        for (int j = 0; j < {n}; ++j) e -= mpc_A[i][j] * c->dx_prev[j];",
            f"        for (int q = 0; q < {m}; ++q) e -= mpc_B[i][q] * c->du_prev[q];",
            f"        c->d[i] += {gain} * (e - c->d[i]);",
            "    }",
            "}",
        ]
    st += [
        f"const {T} r_used = ok ? r : (isfinite(r) ? r : {s.lit(0.0)});",
        f"for (int i = 0; i < {n + m}; ++i) {{",
        f"    {T} acc = mpc_Mr[i] * r_used;",
        f"    for (int j = 0; j < {n}; ++j) acc -= mpc_Md[i][j] * c->d[j];",
        "    t[i] = acc;",
        "}",
        "if (ok) {",
        "    int solved;",
        f"    {T} du[{m}];",
    ]
    st += ["    " + line for line in solver_body]
    st += [
        "    if (!solved) {  /* the LQ law around the target (maglab's fallback) */",
        f"        for (int q = 0; q < {m}; ++q) {{",
        f"            {T} acc = {s.lit(0.0)};",
        f"            for (int j = 0; j < {n}; ++j) acc += mpc_K[q][j] * (t[j] - dx[j]);",
        "            du[q] = acc;",
        "        }",
        "    }",
        f"    for (int q = 0; q < {m}; ++q) uu[q] = mpc_u_op[q] + t[{n} + q] + du[q];",
        "} else {  /* non-finite measurement or reference: hold the target */",
        f"    for (int q = 0; q < {m}; ++q) uu[q] = mpc_u_op[q] + t[{n} + q];",
        "}",
    ]
    for q in range(m):
        expr = f"uu[{q}]"
        if math.isfinite(hi[q]):
            expr = f"({expr} > {s.lit(hi[q])} ? {s.lit(hi[q])} : {expr})"
        if math.isfinite(lo[q]):
            expr = f"(uu[{q}] < {s.lit(lo[q])} ? {s.lit(lo[q])} : {expr})"
        st.append(f"const {T} u{q} = {expr};")
    st.append("if (ok) {")
    st.append(f"    for (int i = 0; i < {n}; ++i) c->dx_prev[i] = dx[i];")
    st += [f"    c->du_prev[{q}] = u{q} - mpc_u_op[{q}];" for q in range(m)]
    st += ["    c->has_prev = 1u;", "} else {", "    c->has_prev = 0u;", "}"]
    return out


def _osqp_part(prog, ctrl, prefix):
    """OSQP's generated solver: ``(init lines, step body, (sources, includes, defines))``;
    the body sets ``solved`` and ``du``."""
    s, T = prog.scalar, prog.scalar.name
    n, m = np.asarray(ctrl._B).shape
    nv, nc = ctrl._qp.n_variables, ctrl._qp.n_constraints
    solver_obj, rho0, settings, origin = _osqp_solver(ctrl)
    files = _codegen(solver_obj, prefix, prog.scalar.is_float)
    prog.extra_files.update(files)
    solver = f"{prefix}_osqp_solver"
    prog.includes += ['"osqp.h"', f'"{prefix}_osqp_workspace.h"', "<math.h>"]
    prog.notes += ["", f"MPC: OSQP's generated solver ({prefix}_osqp/, embedded mode 2) holds",
                   f"its workspace in the static {solver}: one MPC instance per prefix.",
                   f"OSQP solver: {origin}; eps_abs = {settings.get('eps_abs')}, "
                   f"max_iter = {settings.get('max_iter')}."]
    for name, a in (("mpc_Wx", ctrl._Wx), ("mpc_Wd", ctrl._Wd), ("mpc_wr", ctrl._wr),
                    ("mpc_l0", ctrl._l0), ("mpc_u0", ctrl._u0), ("mpc_Su", ctrl._Su)):
        _array(prog, name, a)
    update_q = bool(ctrl._update_q)
    if update_q:
        for name, a in (("mpc_q0", ctrl._q0), ("mpc_Wqx", ctrl._Wqx), ("mpc_Wqd", ctrl._Wqd),
                        ("mpc_wqr", ctrl._wqr)):
            _array(prog, name, a)
    init = [f"osqp_update_rho(&{solver}, (OSQPFloat){s.lit(rho0)});  /* reset(): rho */",
            f"osqp_cold_start(&{solver});  /* reset(): warm start from zeros */"]
    body = [
        f"OSQPFloat lq[{nc}], uq[{nc}];",
        f"for (int i = 0; i < {nc}; ++i) {{",
        f"    {T} off = mpc_wr[i] * r;",
        f"    for (int j = 0; j < {n}; ++j)",
        "        off += mpc_Wx[i][j] * dx[j] + mpc_Wd[i][j] * c->d[j];",
        "    lq[i] = mpc_l0[i] + off; uq[i] = mpc_u0[i] + off;",
        "}",
    ]
    if update_q:
        body += [
            f"OSQPFloat qq[{nv}];",
            f"for (int i = 0; i < {nv}; ++i) {{",
            f"    {T} acc = mpc_q0[i] + mpc_wqr[i] * r;",
            f"    for (int j = 0; j < {n}; ++j)",
            "        acc += mpc_Wqx[i][j] * dx[j] + mpc_Wqd[i][j] * c->d[j];",
            "    qq[i] = acc;",
            "}",
            f"osqp_update_data_vec(&{solver}, qq, lq, uq);",
        ]
    else:
        body.append(f"osqp_update_data_vec(&{solver}, OSQP_NULL, lq, uq);")
    body += [
        f"osqp_solve(&{solver});",
        f"solved = {solver}.info->status_val == OSQP_SOLVED;",
        "if (solved) {",
        f"    for (int q = 0; q < {m}; ++q) {{",
        f"        du[q] = ({T}){solver}.solution->x[{ctrl._iu} + q] * mpc_Su[q];",
        "        solved = solved && isfinite(du[q]);",
        "    }",
        "} else {",
        "    int finite = 1;",
        f"    for (int i = 0; i < {nv}; ++i)",
        f"        finite = finite && isfinite({solver}.solution->x[i]);",
        f"    if (!finite) osqp_cold_start(&{solver});",
        "}",
    ]
    srcs = tuple(sorted(k for k in files if k.endswith(".c")))
    incs = (f"{prefix}_osqp", f"{prefix}_osqp/inc/public", f"{prefix}_osqp/inc/private")
    return init, body, (srcs, incs, ())
