"""MPC through DAQP's C library: the QP that :class:`maglab.control.qp_solvers.DaqpBackend`
solves at runtime, set up and solved by the same C code (the ``daqp`` package's own sources,
vendored in :mod:`maglab.export.daqp_c` at the version of the package, MIT licence; see its
``README.md`` for why they are vendored).

The runtime (``DaqpBackend``): the condensed QP with the slacks eliminated, the moves ``U``
(``nu = Nc m``) the variables, their bounds DAQP's simple bounds and every soft state row a
DAQP soft constraint (weights ``rho = 1 / (2 c_quad)``, ``w = c_lin``)::

    setup(H, 0, As, +1, -1, sense_cold); soft_weights(rho, rho, w, w); settings = ...
    per step: update(f, bupper, blower[, sense_cold when cold]); solve(); polish

The export does exactly that in C. Python writes the constants: the Hessian ``H (nu, nu)``
and the soft rows ``As (nsl, nu)`` (the QP data DAQP's setup reads; DAQP forms its own
factor ``Rinv`` and ``M = As Rinv`` from them in ``NAME_init`` with its own routine, so the
factor is DAQP's to the last bit), the per-step affine maps of the linear term and of the
bounds (``f = f0 + Wfx dx + Wfd d + wfr r``; ``b = b0 + Wbx dx + Wbd d + wbr r``: the rows
of maglab's ``q, l, u`` that DAQP sees), the cold senses, the soft weights and the solver
settings. ``NAME_init`` wires DAQP's workspace to static arrays (what ``setup_daqp``'s
``malloc`` calls would have allocated, sized at export time: no dynamic memory) and runs
``daqp_update_ldp`` with the mask of ``setup_daqp``; ``NAME_step`` builds ``f`` and the
bounds from the estimate and the reference, updates (``DAQP_UPDATE_v | DAQP_UPDATE_d``, and
the senses after a cold start: the warm start keeps DAQP's last working set), solves
(``daqp_solve``), polishes the moves on DAQP's final active set as
:func:`maglab.control.qp_solvers._polish_kernel` does, and applies the first move.

Limits: DAQP's workspace is file-static in ``NAME.c`` (one MPC instance per prefix, as with
OSQP's generated solver). The polish decides the rank of its KKT matrix from the pivots of
its LU factorization (NumPy: from its singular values), so the two can differ only on a
numerically singular active set. ``float32`` compiles DAQP with ``DAQP_SINGLE_PRECISION``;
its primal tolerance is raised to float32's resolution (``_FLOAT32_FLOORS``: the runtime's
``primal_tol = 1e-10`` cannot be met by float rounding), and a QP too ill-conditioned for
float32 is refused (:data:`FLOAT32_MAX_COND`, measured).
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np

from maglab.errors import DesignError

__all__ = ["DAQP_SOURCE_VERSION", "FLOAT32_MAX_COND", "daqp_part", "daqp_sources"]

_SOURCES = Path(__file__).with_name("daqp_c")
#: The ``daqp`` release whose C sources are vendored (``daqp_c/``).
DAQP_SOURCE_VERSION = "0.11.0"
#: float32 floor of DAQP's primal tolerance (the runtime's 1e-10 is below float32's
#: resolution, ~6e-8 relative: a violation test there compares rounding noise)
_FLOAT32_FLOORS = {"primal_tol": 1e-5}
#: float32 is refused above this condition number of the condensed Hessian. Measured on the
#: inteco-rig MPC + KF (Nc = 10, 600 samples of the square run, against the double runtime):
#: N = 10 / 20 / 30 (cond 4.3 / 61 / 353): 7.8e-5 / 5.8e-5 / 7.5e-5 of the command range
#: (criterion 1e-4); N = 50 (cond 4.6e3): 1.9e-4; N = 100 (cond 5.1e5): DAQP cycles to its
#: iteration limit from the first (cold) solve, 0.25 of the range off.
FLOAT32_MAX_COND = 1e3
_UPDATE_ALL = "DAQP_UPDATE_Rinv | DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d | " \
              "DAQP_UPDATE_sense"
_SOFT = 8  # DAQP_SOFT


def daqp_sources(prefix: str) -> dict[str, str]:
    """DAQP's C library (its ``src/*.c``, ``include/*.h`` and ``LICENSE``) under
    ``PREFIX_daqp/``."""
    out = {}
    for path in sorted(_SOURCES.rglob("*")):
        if path.is_file() and (path.suffix in (".c", ".h") or path.name == "LICENSE"):
            out[f"{prefix}_daqp/{path.relative_to(_SOURCES).as_posix()}"] = path.read_text()
    if not any(k.endswith("/api.c") for k in out):
        raise DesignError(f"C export of MPC: DAQP's C sources are missing from {_SOURCES} "
                          "(a broken install of maglab)")
    return out


def _backend_data(ctrl):
    """The runtime backend's QP (its very arrays) and settings; a controller on another QP
    solver gets DAQP's defaults on the same condensed QP (refused for the sparse form)."""
    from maglab.control.qp_solvers import DEFAULT_SOLVER_SETTINGS

    qp = ctrl._qp
    if qp.formulation != "condensed":
        raise DesignError("C export of MPC with --qp-solver daqp needs the condensed QP "
                          f"(this design uses the {qp.formulation} one); design it with "
                          "formulation 'condensed' or export with --qp-solver osqp")
    backend = ctrl._backend
    nu, nsl = qp.Nc * qp.m, qp.N * qp.ns
    if type(backend).__name__ == "DaqpBackend":
        H, As = np.asarray(backend._H), np.asarray(backend._As)
        c_lin, c_quad = np.asarray(backend._c_lin), np.asarray(backend._c_quad)
        settings, origin = dict(backend.settings), "the controller's own (DAQP)"
        warm = bool(backend.warm_start)
    else:
        Hd, Ad = qp.H.toarray(), qp.Acon.toarray()
        H, As = Hd[:nu, :nu], Ad[nu:nu + nsl, :nu]
        c_lin, c_quad = np.asarray(qp.q0[nu:], float), 0.5 * np.diag(Hd)[nu:]
        settings = dict(DEFAULT_SOLVER_SETTINGS["daqp"])
        origin = f"DAQP's defaults (the controller runs {getattr(ctrl, 'solver', '?')})"
        warm = True
    return qp, nu, nsl, H, As, c_lin, c_quad, settings, origin, warm


def _rows(ctrl, nu, nsl):
    """DAQP's rows of maglab's bound vectors: the moves' bounds (rows ``0..nu``), the soft
    rows' lower side (rows ``nu..nu+nsl`` of ``l``) and upper side (rows ``nu+nsl..`` of
    ``u``), which share their offset (the same predicted state)."""
    Wx, Wd, wr = (np.asarray(a, float) for a in (ctrl._Wx, ctrl._Wd, ctrl._wr))
    lo_rows = np.r_[0:nu, nu:nu + nsl]
    up_rows = np.r_[0:nu, nu + nsl:nu + 2 * nsl]
    for a in (Wx, Wd, wr):
        if not np.array_equal(a[lo_rows], a[up_rows]):
            raise DesignError("C export of MPC (DAQP): the soft rows' lower and upper offsets "
                              "differ (maglab.control.mpc_qp changed); update "
                              "maglab.export.daqp_mpc")
    bl0 = np.asarray(ctrl._l0, float)[lo_rows]
    bu0 = np.asarray(ctrl._u0, float)[up_rows]
    return Wx[lo_rows], Wd[lo_rows], wr[lo_rows], bl0, bu0


def daqp_part(prog, ctrl, prefix):
    """DAQP's solver in ``prog``: ``(init lines, step body, (sources, includes, defines))``;
    the body sets ``solved`` and ``du`` (module docstring)."""
    from maglab.export.mpc import _array

    s, T = prog.scalar, prog.scalar.name
    qp, nu, nsl, H, As, c_lin, c_quad, settings, origin, warm = _backend_data(ctrl)
    n, m = np.asarray(ctrl._B).shape
    ncon = nu + nsl
    ntot = nu + nsl  # DAQP: variables + soft constraints
    settings = dict(settings)
    if s.is_float:
        cond = float(np.linalg.cond(H))
        if cond > FLOAT32_MAX_COND:
            raise DesignError(
                f"C export of MPC: --float32 is refused for this design: its condensed "
                f"Hessian's condition number {cond:.3g} exceeds {FLOAT32_MAX_COND:g} (N = "
                f"{qp.N}, Nc = {qp.Nc}); DAQP in float32 then misses 1e-4 of the command "
                "range (measured: N = 50, cond 4.6e3: 1.9e-4; N = 100: it cycles); export in "
                "double or design a shorter horizon (N <= 30 at Nc = 10 on the inteco rig)")
        for key, floor in _FLOAT32_FLOORS.items():
            settings[key] = max(float(settings.get(key, 0.0)), floor)
    Wbx, Wbd, wbr, bl0, bu0 = _rows(ctrl, nu, nsl)
    update_q = bool(ctrl._update_q)
    q0 = np.asarray(ctrl._q0, float)[:nu]
    sense = np.zeros(ncon, dtype=int)
    sense[nu:] = _SOFT
    rho = np.concatenate([np.ones(nu), 1.0 / (2.0 * c_quad)])
    wsoft = np.concatenate([np.zeros(nu), c_lin])
    P = f"{prefix}_daqp"
    files = daqp_sources(prefix)
    prog.extra_files.update(files)
    prog.includes += ['"api.h"', '"daqp.h"', '"utils.h"', "<math.h>"]
    try:
        runtime = metadata.version("daqp")
    except metadata.PackageNotFoundError:
        runtime = "not installed"
    prog.notes += [
        "", f"MPC: DAQP's C library ({P}/, daqp {DAQP_SOURCE_VERSION}, MIT licence: "
        f"{P}/LICENSE;", f"the runtime's daqp package: {runtime}). Its workspace is static "
        f"in this file ({P}_work):", "one MPC instance per prefix. QP: condensed, "
        f"{nu} moves (simple bounds), {nsl} soft rows.",
        f"DAQP settings: {origin}: " + ", ".join(f"{k} = {v!r}" for k, v in settings.items())
        + ("." if not s.is_float else " (float32 floors applied)."),
    ]
    for name, a in (("mpc_H", H), ("mpc_As", As), ("mpc_bl0", bl0), ("mpc_bu0", bu0),
                    ("mpc_Wbx", Wbx), ("mpc_Wbd", Wbd), ("mpc_wbr", wbr),
                    ("mpc_rho", rho), ("mpc_wsoft", wsoft), ("mpc_clin", c_lin),
                    ("mpc_cquad", c_quad), ("mpc_Su", ctrl._Su), ("mpc_f0", q0)):
        if np.asarray(a).size:
            _array(prog, name, a)
    if update_q:
        for name, a in (("mpc_Wfx", np.asarray(ctrl._Wqx)[:nu]),
                        ("mpc_Wfd", np.asarray(ctrl._Wqd)[:nu]),
                        ("mpc_wfr", np.asarray(ctrl._wqr)[:nu])):
            _array(prog, name, a)
    # the scalars and ints this export holds in static memory (DAQP's workspace and the QP's
    # tables; on the AVR const tables are RAM too): a lower bound of its RAM
    tables = sum(np.asarray(a).size for a in (H, As, bl0, bu0, Wbx, Wbd, wbr, rho, wsoft,
                                                 c_lin, c_quad, ctrl._Su, q0))
    if update_q:
        tables += 3 * nu * n
    work_s, work_i = _workspace_sizes(nu, ncon, ntot)
    prog.info.update(static_scalars=int(tables + work_s), static_ints=int(work_i + ncon))
    prog.constants.append(f"static const int mpc_sense_cold[{ncon}] = "
                          f"{{{', '.join(str(int(v)) for v in sense)}}};")
    prog.constants += _statics(P, nu, ncon, ntot) + _polish_c(prog, nu, nsl, P)
    iu = int(ctrl._iu)
    init = [
        "/* DAQP's setup (setup_daqp_main / allocate_daqp_* without malloc, then "
        "daqp_update_ldp) */",
        f"for (int i = 0; i < {nu}; ++i) {P}_f[i] = {s.lit(0.0)};",
        f"for (int i = 0; i < {ncon}; ++i) {{ {P}_bu[i] = {s.lit(1.0)}; "
        f"{P}_bl[i] = {s.lit(-1.0)}; }}",
        f"{P}_wire();",
        f"(void)daqp_update_ldp({_UPDATE_ALL}, &{P}_work, &{P}_qp);",
        f"(void)daqp_set_soft_weights(&{P}_work, (c_float *)mpc_rho, (c_float *)mpc_rho, "
        f"(c_float *)mpc_wsoft, (c_float *)mpc_wsoft);",
    ]
    for key, value in settings.items():
        lit = str(int(value)) if isinstance(value, (bool, int, np.integer)) else \
            f"(c_float){s.lit(float(value))}"
        init.append(f"{P}_settings.{key} = {lit};")
    if {"rho_soft", "w_soft"} & set(settings):
        init.append(f"daqp_refresh_soft_weights(&{P}_work);")
    init.append(f"{P}_cold = 1;  /* reset(): a cold start */")
    body = [
        "/* DAQP's vectors: f = q[:nu], the moves' bounds and the soft rows' sides */",
        f"for (int i = 0; i < {nu}; ++i) {{",
    ]
    if update_q:
        body += [f"    {T} acc = mpc_f0[i] + mpc_wfr[i] * r;",
                 f"    for (int j = 0; j < {n}; ++j)",
                 "        acc += mpc_Wfx[i][j] * dx[j] + mpc_Wfd[i][j] * c->d[j];",
                 f"    {P}_f[i] = acc;"]
    else:
        body.append(f"    {P}_f[i] = mpc_f0[i];")
    body += [
        "}",
        f"for (int i = 0; i < {ncon}; ++i) {{",
        f"    {T} off = mpc_wbr[i] * r;",
        f"    for (int j = 0; j < {n}; ++j)",
        "        off += mpc_Wbx[i][j] * dx[j] + mpc_Wbd[i][j] * c->d[j];",
        f"    {P}_bl[i] = mpc_bl0[i] + off; {P}_bu[i] = mpc_bu0[i] + off;",
        "}",
        "{",
        "    int mask = DAQP_UPDATE_v | DAQP_UPDATE_d;",
        f"    if ({P}_cold) mask |= DAQP_UPDATE_sense;  /* else: DAQP's last working set */",
        f"    (void)daqp_update_ldp(mask, &{P}_work, &{P}_qp);",
        "}",
        "DAQPResult res;",
        f"res.x = {P}_x; res.lam = {P}_lam_out;",
        f"daqp_solve(&res, &{P}_work);",
        "solved = res.exitflag == DAQP_EXIT_OPTIMAL || res.exitflag == DAQP_EXIT_SOFT_OPTIMAL;",
        f"{P}_cold = {'!solved' if warm else '1'};",
        "if (solved) {",
        f"    {T} w[{nu}];",
        f"    {P}_polished(w);",
        f"    for (int q = 0; q < {m}; ++q) {{",
        f"        du[q] = w[{iu} + q] * mpc_Su[q];",
        "        solved = solved && isfinite(du[q]);",
        "    }",
        "}",
    ]
    srcs = tuple(sorted(k for k in files if k.endswith(".c")))
    defines = ("DAQP_SINGLE_PRECISION",) if s.is_float else ()
    return init, body, (srcs, (f"{P}/include",), defines)


def _workspace_arrays(nu, ncon, ntot):
    """``(type, name, size)`` of DAQP's workspace arrays (:func:`_statics`)."""
    n, m, ms = nu, ncon, nu
    mA = m - ms
    return [("c_float", "lam", ntot + 1), ("c_float", "lam_star", ntot + 1),
            ("int", "WS", ntot + 1), ("c_float", "D", ntot + 1),
            ("c_float", "xldl", ntot + 1), ("c_float", "zldl", ntot + 1),
            ("c_float", "L", (ntot + 1) * (ntot + 2) // 2), ("c_float", "u", n),
            ("c_float", "xold", n), ("int", "prox_mask", n), ("c_float", "scaling", m),
            ("c_float", "M", max(n * mA, 1)), ("c_float", "Mu", max(mA, 1)),
            ("c_float", "dupper", m), ("c_float", "dlower", m), ("int", "sense", m),
            ("c_float", "Rinv", n * (n + 1) // 2), ("c_float", "v", n),
            ("c_float", "soft", 4 * m), ("c_float", "f", n), ("c_float", "bu", m),
            ("c_float", "bl", m), ("c_float", "x", n), ("c_float", "lam_out", m)]


def _workspace_sizes(nu, ncon, ntot):
    """``(scalars, ints)`` of DAQP's workspace arrays."""
    arrays = _workspace_arrays(nu, ncon, ntot)
    return (sum(k for t, _, k in arrays if t == "c_float"),
            sum(k for t, _, k in arrays if t == "int"))


def _statics(P, nu, ncon, ntot):
    """DAQP's workspace and the arrays ``allocate_daqp_workspace`` / ``allocate_daqp_ldp``
    would allocate, and the function that wires them (``NAME_init`` calls it)."""
    n, m, ms = nu, ncon, nu
    mA = m - ms
    arrays = _workspace_arrays(nu, ncon, ntot)
    out = [f"/* DAQP's workspace (what setup_daqp would malloc; sizes: n = {n}, m = {m}, "
           f"ms = {ms}, n + soft = {ntot}) */"]
    out += [f"static {t} {P}_{name}[{size}];" for t, name, size in arrays]
    out += [f"static DAQPSettings {P}_settings;", f"static DAQPWorkspace {P}_work;",
            f"static DAQPProblem {P}_qp;", f"static int {P}_cold;", "",
            f"static void {P}_wire(void) {{",
            f"    DAQPWorkspace *w = &{P}_work;",
            "    memset(w, 0, sizeof *w);",
            f"    daqp_default_settings(&{P}_settings);",
            f"    w->settings = &{P}_settings;",
            "    /* allocate_daqp_workspace(w, n, ns) */",
            f"    w->n = {n};"]
    for name in ("lam", "lam_star", "WS", "D", "xldl", "zldl", "L", "xold", "prox_mask"):
        out.append(f"    w->{name} = {P}_{name};")
    out += [f"    for (int i = 0; i < {n}; ++i) {{ {P}_u[i] = 0; {P}_prox_mask[i] = 0; }}",
            f"    w->u = {P}_u; w->x = {P}_u;",
            "    w->n_prox = 0; w->state = 0; w->soft_slack = 0; w->outer_iter = 1;",
            "    reset_daqp_workspace(w);",
            "    /* allocate_daqp_ldp(w, n, m, ms, 1, 1) */",
            f"    for (int i = 0; i < {ms}; ++i) {P}_scaling[i] = 1;",
            f"    w->scaling = {P}_scaling; w->M = {P}_M;",
            f"    w->Mu = {'NULL' if mA == 0 else f'{P}_Mu'};",
            f"    w->dupper = {P}_dupper; w->dlower = {P}_dlower; w->sense = {P}_sense;",
            f"    w->Rinv = {P}_Rinv; w->v = {P}_v;",
            "    /* daqp_allocate_soft_weights(w): one zeroed block (0: the settings' weight) */",
            f"    for (int i = 0; i < {4 * m}; ++i) {P}_soft[i] = 0;",
            f"    w->rho_ls = {P}_soft; w->rho_us = {P}_soft + {m}; w->w_ls = {P}_soft + {2 * m}; "
            f"w->w_us = {P}_soft + {3 * m};",
            "    /* the problem: the condensed QP's constants, the step's vectors */",
            f"    {P}_qp.n = {n}; {P}_qp.m = {m}; {P}_qp.ms = {ms};",
            f"    {P}_qp.H = (c_float *)mpc_H; {P}_qp.f = {P}_f;",
            f"    {P}_qp.A = {'(c_float *)mpc_As' if mA else 'NULL'};",
            f"    {P}_qp.bupper = {P}_bu; {P}_qp.blower = {P}_bl;",
            f"    {P}_qp.sense = (int *)mpc_sense_cold;",
            f"    {P}_qp.break_points = NULL; {P}_qp.nh = 0; {P}_qp.problem_type = 0;",
            "}", ""]
    return out


def _polish_c(prog, nu, nsl, name):
    """``static void NAME_daqp_polished(T *w)``: the moves of
    :func:`maglab.control.qp_solvers._solution_kernel` (DAQP's result polished on its final
    active set), written into ``w[nu]``."""
    s, T = prog.scalar, prog.scalar.name
    eps = "FLT_EPSILON" if s.is_float else "DBL_EPSILON"
    dmax = 2 * nu  # nf free moves + ne held rows, ne <= nf (else the KKT matrix is singular)
    prog.includes.append("<float.h>")
    prog.includes.append("<string.h>")
    X, LAM, BL, BU, F = (f"{name}_x", f"{name}_lam_out", f"{name}_bl", f"{name}_bu",
                         f"{name}_f")
    soft = nsl > 0
    lines = [
        "/* DAQP's moves polished on its final active set (maglab.control.qp_solvers."
        "_polish_kernel):", "   the active bounds set exactly, the rest from the reduced KKT "
        "system; kept if it confirms the set */",
        f"static int {name}_polish({T} *U) {{",
        f"    {T} Heff[{nu}][{nu}], feff[{nu}], K[{dmax}][{dmax}], rhs[{dmax}];",
        f"    int fixed[{nu}], free_[{nu}], nf = 0, ne = 0;",
        f"    int held[{max(nsl, 1)}];",
        f"    for (int a = 0; a < {nu}; ++a) {{ feff[a] = {F}[a]; "
        f"for (int b = 0; b < {nu}; ++b) Heff[a][b] = mpc_H[a][b]; }}",
        f"    for (int i = 0; i < {nu}; ++i) {{",
        f"        fixed[i] = {LAM}[i] != 0 || {X}[i] < {BL}[i] || {X}[i] > {BU}[i];",
        f"        if (fixed[i]) U[i] = fabs({X}[i] - {BL}[i]) <= fabs({X}[i] - {BU}[i]) ? "
        f"{BL}[i] : {BU}[i];",
        "        else free_[nf++] = i;",
        "    }",
    ]
    if soft:
        lines += [
            f"    for (int j = 0; j < {nsl}; ++j) {{",
            f"        const {T} lj = {LAM}[{nu} + j];",
            "        held[j] = 0;",
            "        if (lj == 0) continue;",
            "        if (fabs(lj) > mpc_clin[j]) {  /* violated: its slack cost enters */",
            f"            const {T} b = lj > 0 ? {BU}[{nu} + j] : {BL}[{nu} + j];",
            f"            const {T} sg = lj > 0 ? {s.lit(1.0)} : {s.lit(-1.0)};",
            f"            for (int a = 0; a < {nu}; ++a) {{",
            f"                feff[a] += mpc_As[j][a] * ({s.lit(-2.0)} * mpc_cquad[j] * b + "
            "mpc_clin[j] * sg);",
            f"                for (int b2 = 0; b2 < {nu}; ++b2)",
            f"                    Heff[a][b2] += {s.lit(2.0)} * mpc_cquad[j] * mpc_As[j][a] * "
            "mpc_As[j][b2];",
            "            }",
            "        } else {",
            "            held[j] = lj > 0 ? 1 : -1;",
            "            ++ne;",
            "        }",
            "    }",
        ]
    lines += [
        "    if (nf == 0) return 1;",
        "    if (ne > nf) return 0;  /* more equalities than free moves: singular */",
        "    const int dim = nf + ne;",
        "    for (int a = 0; a < nf; ++a) {",
        "        const int ia = free_[a];",
        f"        {T} acc = -feff[ia];",
        f"        for (int i = 0; i < {nu}; ++i) if (fixed[i]) acc -= Heff[ia][i] * U[i];",
        "        rhs[a] = acc;",
        "        for (int b = 0; b < nf; ++b) K[a][b] = Heff[ia][free_[b]];",
        "        for (int b = nf; b < dim; ++b) K[a][b] = 0;",
        "    }",
    ]
    if soft:
        lines += [
            "    for (int j = 0, e = nf; j < " + str(nsl) + "; ++j) {",
            "        if (held[j] == 0) continue;",
            f"        {T} acc = held[j] > 0 ? {BU}[{nu} + j] : {BL}[{nu} + j];",
            f"        for (int i = 0; i < {nu}; ++i) if (fixed[i]) acc -= mpc_As[j][i] * U[i];",
            "        rhs[e] = acc;",
            "        for (int b = 0; b < dim; ++b) K[e][b] = 0;",
            "        for (int a = 0; a < nf; ++a) { K[e][a] = mpc_As[j][free_[a]]; "
            "K[a][e] = mpc_As[j][free_[a]]; }",
            "        ++e;",
            "    }",
        ]
    lines += [
        "    /* LU with partial pivoting; a pivot at rounding level: rank-deficient */",
        f"    {T} big = 0;",
        "    for (int a = 0; a < dim; ++a) for (int b = 0; b < dim; ++b) "
        "if (fabs(K[a][b]) > big) big = fabs(K[a][b]);",
        f"    const {T} tol = big * ({T})dim * {eps};",
        "    for (int k = 0; k < dim; ++k) {",
        "        int p = k;",
        "        for (int a = k + 1; a < dim; ++a) if (fabs(K[a][k]) > fabs(K[p][k])) p = a;",
        "        if (!(fabs(K[p][k]) > tol)) return 0;",
        "        if (p != k) {",
        f"            for (int b = 0; b < dim; ++b) {{ const {T} tmp = K[k][b]; "
        "K[k][b] = K[p][b]; K[p][b] = tmp; }",
        f"            const {T} tmp = rhs[k]; rhs[k] = rhs[p]; rhs[p] = tmp;",
        "        }",
        "        for (int a = k + 1; a < dim; ++a) {",
        f"            const {T} l = K[a][k] / K[k][k];",
        "            for (int b = k; b < dim; ++b) K[a][b] -= l * K[k][b];",
        "            rhs[a] -= l * rhs[k];",
        "        }",
        "    }",
        "    for (int k = dim - 1; k >= 0; --k) {",
        f"        {T} acc = rhs[k];",
        "        for (int b = k + 1; b < dim; ++b) acc -= K[k][b] * rhs[b];",
        "        rhs[k] = acc / K[k][k];",
        "    }",
        "    /* confirm: finite, the free moves inside their bounds and near DAQP's */",
        "    for (int a = 0; a < nf; ++a) {",
        "        const int i = free_[a];",
        f"        const {T} v = rhs[a];",
        f"        if (!isfinite(v) || v < {BL}[i] || v > {BU}[i] || fabs(v - {X}[i]) > "
        f"{s.lit(1e-6)})",
        "            return 0;",
        "    }",
        "    for (int a = 0; a < nf; ++a) U[free_[a]] = rhs[a];",
        "    return 1;",
        "}",
        "",
        f"static void {name}_polished({T} *w) {{",
        "    int inside = 1;",
        f"    for (int i = 0; i < {nu}; ++i)",
        f"        if ({LAM}[i] != 0 || {X}[i] < {BL}[i] || {X}[i] > {BU}[i]) {{ inside = 0; "
        "break; }",
        "    int code = 0;",
        f"    if (!inside) code = {name}_polish(w) ? 1 : -1;",
        f"    if (code != 1) for (int i = 0; i < {nu}; ++i) w[i] = {X}[i];",
        "}",
        "",
    ]
    return lines

