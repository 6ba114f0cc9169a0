"""C for the linear forms of :mod:`maglab.linear.forms`: the very matrices the Python runtime
and the compiled loop run, with their clip, anti-windup and first-sample rules.

Controller (``w = [measurement; reference]``; the module docstring of
:mod:`maglab.linear.forms`)::

    xc[0] = xc0 + Fc (w[0] - w0)                      (first sample after init)
    v = u0 + Cc xc + Dc (w - w0),   u = clip(v, u_min, u_max)
    xc+ = Ac xc + Bc (w - w0) + Bs (u - u0)           (Bc term of a windup state dropped
                                                       while it pushes a clipped v further out)

Estimator: ``x_hat = Ae x_hat_prev + Be u_prev + Le y + ce``.

In ``--float32`` a controller form without conditionally integrated states is written in its
modal coordinates (:mod:`maglab.export.modal`: the same law, ``z+ = L z + B' (w - w0) + Bs'
(u - v)``), which keeps a polynomial controller's undamped modes clear of its states'
rounding; the double export keeps the form's own coordinates (and its bits).

Every product is written out with its constant (exact zeros dropped) and summed in the order
of :mod:`maglab.sim.compiled_loop` (constant first, then the matrices left to right), so the
double export reproduces maglab's runtime to the last bits in practice.
"""

from __future__ import annotations

import math

import numpy as np

from maglab.export.modal import modal_form
from maglab.export.program import Coef, CProgram, combination
from maglab.linear.forms import ControllerForm, EstimatorForm

__all__ = ["controller_stage", "estimator_stage"]


def _entry(M, i, j) -> Coef:
    v = M[i][j]
    return v if isinstance(v, str) else float(v)


def estimator_stage(prog: CProgram, form: EstimatorForm, *, x0, y_expr: str = "y",
                    u_prev_expr: str = "c->u_prev") -> list[str]:
    """Add the estimator's state ``c->xe`` to ``prog`` (initialised to ``x0``) and its update
    to ``prog.step``; returns the C expressions of the new estimate's entries."""
    s, T = prog.scalar, prog.scalar.name
    n, m, p = form.Ae.shape[0], form.Be.shape[1], form.Le.shape[1]
    prog.fields.append(f"{T} xe[{n}]")
    prog.init += [f"c->xe[{i}] = {s.lit(x0[i])};" for i in range(n)]
    prog.step.append("/* estimator: x_hat = Ae x_hat_prev + Be u_prev + Le y + ce */")
    for i in range(n):
        terms = ([(form.Ae[i, q], f"c->xe[{q}]") for q in range(n)]
                 + [(form.Be[i, q], f"{u_prev_expr}[{q}]") for q in range(m)]
                 + [(form.Le[i, q], f"{y_expr}[{q}]") for q in range(p)])
        prog.step.append(f"const {T} xe{i} = {combination(s, terms, float(form.ce[i]))};")
    prog.step += [f"c->xe[{i}] = xe{i};" for i in range(n)]
    return [f"c->xe[{i}]" for i in range(n)]


def controller_stage(prog: CProgram, form: ControllerForm, measurement: list[str], *,
                     matrices: dict | None = None) -> None:
    """Add the controller's state ``c->xc`` and its step to ``prog``; ``measurement`` are the
    C expressions of the measurement entries of ``w`` (the reference is ``reference``).

    ``matrices`` may replace ``Ac``, ``Bc``, ``Cc``, ``Dc``, ``Bs`` by nested lists whose
    entries are numbers or C expressions (the scheduled PID's gain-dependent entries); the
    form's own arrays give the shapes, offsets, bounds and rules.
    """
    s, T = prog.scalar, prog.scalar.name
    mats = {k: getattr(form, k) for k in ("Ac", "Bc", "Cc", "Dc", "Bs")}
    mats.update(matrices or {})
    Ac, Bc, Cc, Dc, Bs = (mats[k] for k in ("Ac", "Bc", "Cc", "Dc", "Bs"))
    Fc, xc0 = form.Fc, form.xc0
    nc, nw, m = form.Ac.shape[0], form.Dc.shape[1], form.Dc.shape[0]
    if len(measurement) != nw - 1:
        raise ValueError(f"controller_stage: {len(measurement)} measurement entries for nw={nw}")
    modal = modal_form(form) if s.is_float and matrices is None else None
    if modal is not None:
        Cc, Bs, Fc, xc0 = modal.Cc, modal.Bs, modal.Fc, modal.xc0
        prog.notes += ["", "float32: the controller runs in the modal coordinates of its "
                       "unsaturated dynamics", "(xc = V z; poles " + ", ".join(
                           f"{p.real:.6g}{p.imag:+.3g}j" if p.imag else f"{p.real:.6g}"
                           for p in modal.poles) + "): maglab.export.modal."]
    if nc:
        prog.fields.append(f"{T} xc[{nc}]")
        prog.init += [f"c->xc[{i}] = {s.lit(xc0[i])};" for i in range(nc)]
    prog.step.append("/* controller: w - w0 (measurement entries, then the reference) */")
    sources = list(measurement) + ["reference"]
    for q in range(nw):
        prog.step.append(f"const {T} dw{q} = {sources[q]} - {s.lit(form.w0[q])};")
    if np.any(Fc != 0.0) and nc:
        prog.fields.append("unsigned char started")
        prog.init.append("c->started = 0u;")
        prog.step.append("if (!c->started) { /* xc = xc0 + Fc (w - w0): first sample only */")
        for i in range(nc):
            terms = [(float(Fc[i, q]), f"dw{q}") for q in range(nw)]
            if any(t[0] != 0.0 for t in terms):
                prog.step.append(f"    c->xc[{i}] = {combination(s, terms, f'c->xc[{i}]')};")
        prog.step += ["    c->started = 1u;", "}"]
    prog.step.append("/* v = u0 + Cc xc + Dc (w - w0); u = clip(v, u_min, u_max) */")
    for q in range(m):
        terms = ([(_entry(Cc, q, i), f"c->xc[{i}]") for i in range(nc)]
                 + [(_entry(Dc, q, j), f"dw{j}") for j in range(nw)])
        prog.step.append(f"const {T} v{q} = {combination(s, terms, float(form.u0[q]))};")
        lo, hi = float(form.u_min[q]), float(form.u_max[q])
        expr = f"v{q}"
        if math.isfinite(hi):
            expr = f"({expr} > {s.lit(hi)} ? {s.lit(hi)} : {expr})"
        if math.isfinite(lo):
            expr = f"(v{q} < {s.lit(lo)} ? {s.lit(lo)} : {expr})"
        prog.step.append(f"const {T} u{q} = {expr};")
    if not nc:
        return
    if modal is not None:
        _modal_update(prog, modal, nw, m)
        return
    prog.step.append("/* xc+ = Ac xc + Bc (w - w0) + Bs (u - u0), conditional integration */")
    has_bs = any(_entry(Bs, i, q) != 0.0 for i in range(nc) for q in range(m))
    if has_bs:
        for q in range(m):
            prog.step.append(f"const {T} du{q} = u{q} - {s.lit(form.u0[q])};")
    for i in range(nc):
        a_terms = [(_entry(Ac, i, q), f"c->xc[{q}]") for q in range(nc)]
        b_terms = [(_entry(Bc, i, q), f"dw{q}") for q in range(nw)]
        s_terms = ([(_entry(Bs, i, q), f"du{q}") for q in range(m)] if has_bs else [])
        if form.windup[i] and any(t[0] != 0.0 for t in b_terms):
            prog.step.append(f"{T} inc{i} = {combination(s, b_terms)};")
            for q in range(m):
                cq = _entry(Cc, q, i)
                if cq == 0.0:
                    continue
                lo, hi = float(form.u_min[q]), float(form.u_max[q])
                push = f"{cq if isinstance(cq, str) else s.lit(cq)} * inc{i}"
                cond = []
                if math.isfinite(hi):
                    cond.append(f"(v{q} > {s.lit(hi)} && {push} > {s.lit(0.0)})")
                if math.isfinite(lo):
                    cond.append(f"(v{q} < {s.lit(lo)} && {push} < {s.lit(0.0)})")
                if cond:
                    prog.step.append(f"if ({' || '.join(cond)}) inc{i} = {s.lit(0.0)};")
            expr = combination(s, a_terms + [(1.0, f"inc{i}")] + s_terms)
        else:
            expr = combination(s, a_terms + b_terms + s_terms)
        prog.step.append(f"const {T} xc{i} = {expr};")
    prog.step += [f"c->xc[{i}] = xc{i};" for i in range(nc)]


def _modal_update(prog: CProgram, modal, nw: int, m: int) -> None:
    """``z+ = L z + B' (w - w0) + Bs' (u - v)``: the clip's excess ``u - v`` is exactly zero
    while nothing clips (:mod:`maglab.export.modal`)."""
    s, T = prog.scalar, prog.scalar.name
    nc = modal.L.shape[0]
    prog.step.append("/* z+ = L z + B (w - w0) + Bs (u - v): modal, the clip's excess fed back */")
    has_bs = bool(np.any(modal.Bs != 0.0))
    if has_bs:
        prog.step += [f"const {T} e{q} = u{q} - v{q};" for q in range(m)]
    for i in range(nc):
        terms = ([(float(modal.L[i, q]), f"c->xc[{q}]") for q in range(nc)]
                 + [(float(modal.B[i, q]), f"dw{q}") for q in range(nw)]
                 + ([(float(modal.Bs[i, q]), f"e{q}") for q in range(m)] if has_bs else []))
        prog.step.append(f"const {T} xc{i} = {combination(s, terms)};")
    prog.step += [f"c->xc[{i}] = xc{i};" for i in range(nc)]


def output_stage(prog: CProgram, m: int, *, keep_u_prev: bool) -> None:
    """Write ``u`` (and keep it as the next ``u_prev``)."""
    for q in range(m):
        prog.step.append(f"u[{q}] = u{q};")
    if keep_u_prev:
        prog.step += [f"c->u_prev[{q}] = u{q};" for q in range(m)]
