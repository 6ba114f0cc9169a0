"""C export speed (issue 16): export + compile time, host step time of the exported LQI + KF
and of the exported MPC + KF, and the embedded cost table (cycles per step on simavr,
instructions per step on qemu), each export's own flash and static RAM
(``maglab.export.targets.footprint``) against a board: ATmega328P (32 KB / 2 KB), STM32F103RB
(Cortex-M3, 128 KB / 20 KB), STM32F303RE (Cortex-M4F, 512 KB / 64 KB).

    PYTHONPATH=src python benchmarks/bench_export.py [--steps 200] [--no-embedded]
        [--mpc-horizons 100,20,10] [--mpc-steps 20] [--only-mpc] [--mpc-host]

Host step, LQI + KF: the exported ``NAME_step`` timed in a native C loop (1e6 steps over a
recorded run, ``clock_gettime``), against maglab's Python runtime on the same samples (the
peer the C must reproduce) and a minimal hand-written C loop of the same computation with
dense matrix-vector products (the limit: what a careful hand-written controller costs).

Host step, MPC + KF (``--mpc-host`` alone; N = 100, 20, 10 at Nc = 10): the DAQP export timed
one step at a time in a native loop (each sample its fastest of 20 passes from ``NAME_init``:
mean, p99.9, worst, against the rig's 1 ms) and through cffi (the rig loop's path), against
the OSQP-codegen export of the same design, maglab's Python runtime (DAQP backend) and the
limit: DAQP's own update + solve alone, in a native loop, on the QP vectors the runtime
recorded (what is left without maglab's wrapping: estimator, affine maps, polish).

Embedded MPC rows: DAQP exports in double and float32 (float32 refused where its conditioning
limit says so, one line), the AVR refused with its footprint.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from maglab.experiments.designs import design_controller, design_estimator
from maglab.export import export_c, measurement_routing
from maglab.export.host import c_compiler, compile_shared
from maglab.export.reference import python_commands
from maglab.export.targets import missing_tools, run_on_target
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, reference_by_name, simulate

_TIMER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "@P@.h"
#include "inputs.h"
static const double Y_IN[K_STEPS][N_Y] = Y_DATA;
static const double R_IN[K_STEPS] = R_DATA;
@EXTRA@
int main(void)
{
    @P@_t c; @P@_init(&c);
    double u[4] = {0}; double sink = 0.0;
    struct timespec a, b;
    const long reps = 1000000L;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long k = 0; k < reps; ++k) {
        const int i = (int)(k % K_STEPS);
        @CALL@;
        sink += u[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.3f %g\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / reps, sink);
    return 0;
}
"""

#: one step timed at a time, the record run @REPS@ times from NAME_init: each sample's time is
#: its fastest pass (its compute: a pass preempted by another process on a shared machine
#: does not count), then their mean, 99.9th percentile and worst (the MPC's host step against
#: the rig's 1 ms). @STEP@: the export's step, or (the limit) DAQP's update + solve alone on
#: the runtime's recorded QP vectors
_STEP_TIMER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@INCLUDE@"
#include "inputs.h"
static const double Y_IN[K_STEPS][N_Y] = Y_DATA;
static const double R_IN[K_STEPS] = R_DATA;
@EXTRA@
static double times[K_STEPS];
static int cmp(const void *a, const void *b)
{ const double x = *(const double *)a, y = *(const double *)b; return (x > y) - (x < y); }
int main(void)
{
    @P@_t c;
    double u[4] = {0}, sink = 0.0, total = 0.0;
    struct timespec a, b;
    for (int i = 0; i < K_STEPS; ++i) times[i] = 1e300;
    for (int pass = 0; pass < @REPS@; ++pass) {
        @P@_init(&c);
        for (int i = 0; i < K_STEPS; ++i) {
            clock_gettime(CLOCK_MONOTONIC, &a);
            @STEP@;
            clock_gettime(CLOCK_MONOTONIC, &b);
            const double ns = (b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec);
            if (ns < times[i]) times[i] = ns;
            sink += u[0];
        }
    }
    for (int i = 0; i < K_STEPS; ++i) total += times[i];
    qsort(times, K_STEPS, sizeof times[0], cmp);
    printf("%.3f %.3f %.3f %g\n", total / K_STEPS, times[(int)(0.999 * (K_STEPS - 1))],
           times[K_STEPS - 1], sink);
    return 0;
}
"""

#: the limit's step: DAQP's update and solve on the recorded vectors (NAME.c included for its
#: static workspace), as the export's step runs them
_LIMIT_STEP = r"""
{
    for (int j = 0; j < NU; ++j) @D@_f[j] = QF[i][j];
    for (int j = 0; j < NCON; ++j) { @D@_bu[j] = QBU[i][j]; @D@_bl[j] = QBL[i][j]; }
    int mask = DAQP_UPDATE_v | DAQP_UPDATE_d;
    if (@D@_cold) mask |= DAQP_UPDATE_sense;
    (void)daqp_update_ldp(mask, &@D@_work, &@D@_qp);
    DAQPResult res; res.x = @D@_x; res.lam = @D@_lam_out;
    daqp_solve(&res, &@D@_work);
    @D@_cold = !(res.exitflag == 1 || res.exitflag == 2);
    u[0] = @D@_x[0];
}
"""

#: the same LQI + KF as dense loops over the form's matrices (the hand-written limit)
_HAND = r"""
#define NX @NX@
#define NP @NP@
#define NW @NW@
static const double Ae[NX][NX] = @AE@, Be[NX] = @BE@, Le[NX][NP] = @LE@, ce[NX] = @CE@;
static const double Ac = @AC@, Cc = @CC@, Dc[NW] = @DC@, Bc[NW] = @BC@, w0[NW] = @W0@, u0 = @U0@;
typedef struct { double xe[NX], xc, up; } hand_t;
static void hand_step(hand_t *h, const double *y, double r, double *u)
{
    double xn[NX], w[NW];
    for (int i = 0; i < NX; ++i) {
        double acc = ce[i];
        for (int j = 0; j < NX; ++j) acc += Ae[i][j] * h->xe[j];
        acc += Be[i] * h->up;
        for (int j = 0; j < NP; ++j) acc += Le[i][j] * y[j];
        xn[i] = acc;
    }
    for (int i = 0; i < NX; ++i) { h->xe[i] = xn[i]; w[i] = xn[i] - w0[i]; }
    w[NX] = r - w0[NX];
    double v = u0 + Cc * h->xc, inc = 0.0;
    for (int j = 0; j < NW; ++j) { v += Dc[j] * w[j]; inc += Bc[j] * w[j]; }
    const double us = v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v);
    if (@WU@ && ((v > 1.0 && Cc * inc > 0.0) || (v < 0.0 && Cc * inc < 0.0))) inc = 0.0;
    h->xc = Ac * h->xc + inc; h->up = us; *u = us;
}
"""


def _c_list(a):
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        return "{" + ", ".join(repr(float(v)) for v in a) + "}"
    return "{" + ", ".join(_c_list(r) for r in a) + "}"


def _inputs(Y, R):
    rows = ", ".join(_c_list(r) for r in Y)
    return (f"#define K_STEPS {len(R)}\n#define N_Y {Y.shape[1]}\n"
            f"#define Y_DATA {{{rows}}}\n#define R_DATA {_c_list(R)}\n")


def _native_ns(ex, Y, R, work: Path, *, hand=None) -> float:
    ex.write(work)
    (work / "inputs.h").write_text(_inputs(Y, R))
    call = f"{ex.prefix}_step(&c, Y_IN[i], R_IN[i], u)"
    extra = ""
    if hand is not None:
        extra = hand + "static hand_t hs;\n"
        call = "hand_step(&hs, Y_IN[i], R_IN[i], u)"
    (work / "timer.c").write_text(_TIMER.replace("@P@", ex.prefix).replace("@CALL@", call)
                                  .replace("@EXTRA@", extra))
    exe = work / ("hand" if hand else "timer")
    _build(ex, work, work / "timer.c", exe)
    best = min(float(subprocess.run([str(exe)], capture_output=True, text=True,
                                    check=True).stdout.split()[0]) for _ in range(3))
    return best


def _build(ex, work: Path, main_c: Path, exe: Path, *, own=None) -> None:
    """``main_c`` linked with the export (its solver's include folders, defines and cached
    library objects: the flags of ``compile_shared``); ``own``: the export's own sources to
    compile (default all but the library's)."""
    from maglab.export.host import build_flags, library_objects

    cc = c_compiler()
    flags = [*build_flags(ex), "-Wno-unused-function", f"-I{work}"]
    flags += [f"-I{work / d}" for d in ex.include_dirs] + [f"-D{d}" for d in ex.defines]
    objs = library_objects(ex, work, cc, flags)
    if own is None:
        own = [str(work / s) for s in ex.sources if s not in ex.library_sources]
    subprocess.run([cc, *flags, str(main_c), *own, *map(str, objs), "-o", str(exe), "-lm"],
                   check=True)


def _step_times(ex, Y, R, work: Path, *, reps: int, qps=None) -> tuple[float, ...]:
    """``(mean, p99.9, worst)`` ns of one ``NAME_step`` over the record, each sample's time
    its fastest of ``reps`` passes (``NAME_init`` before each), timed one step at a time in a
    native loop (:data:`_STEP_TIMER`); with ``qps``
    (DAQP's ``f, bu, bl`` per sample of the runtime, :func:`_runtime_times`) the limit
    instead: DAQP's update and solve alone on them."""
    ex.write(work)
    (work / "inputs.h").write_text(_inputs(Y, R))
    text = _STEP_TIMER.replace("@REPS@", str(int(reps)))
    if qps is None:
        text = text.replace("@INCLUDE@", f"{ex.prefix}.h").replace("@EXTRA@", "")
        text = text.replace("@STEP@", f"{ex.prefix}_step(&c, Y_IN[i], R_IN[i], u)")
        own = None
    else:
        F, BU, BL = qps
        extra = (f"#define NU {F.shape[1]}\n#define NCON {BU.shape[1]}\n"
                 f"static const double QF[K_STEPS][NU] = {_c_list(F)};\n"
                 f"static const double QBU[K_STEPS][NCON] = {_c_list(BU)};\n"
                 f"static const double QBL[K_STEPS][NCON] = {_c_list(BL)};\n")
        text = text.replace("@INCLUDE@", f"{ex.prefix}.c").replace("@EXTRA@", extra)
        text = text.replace("@STEP@", _LIMIT_STEP.replace("@D@", f"{ex.prefix}_daqp"))
        own = []
    text = text.replace("@P@", ex.prefix)
    (work / "steps.c").write_text(text)
    exe = work / "steps"
    _build(ex, work, work / "steps.c", exe, own=own)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1]), float(out[2])


def _runtime_times(ctrl, est, Y, R):
    """maglab's Python runtime on the record: ``(mean step [s], worst step [s], qps)`` with
    ``qps = (f, bu, bl)``: the QP of every step in DAQP's layout (for the limit)."""
    from maglab.export.api import _estimator_initial

    _, _, _, index = measurement_routing(ctrl, est)
    ctrl.reset()
    _, u_prev = _estimator_initial(est)
    qp = ctrl._qp
    nu, nsl = qp.Nc * qp.m, qp.N * qp.ns
    steps, F, BU, BL = [], [], [], []
    for k in range(len(R)):
        a = time.perf_counter()
        xh = est.update(np.asarray(Y[k], dtype=float), u_prev)
        u_prev = np.array(ctrl.step(xh[index], float(R[k])))
        steps.append(time.perf_counter() - a)
        p = ctrl.qp_problem(xh[index], float(R[k]))  # the QP that step solved
        F.append(p["q"][:nu])
        BU.append(np.concatenate([p["u"][:nu], p["u"][nu + nsl:nu + 2 * nsl]]))
        BL.append(np.concatenate([p["l"][:nu], p["l"][nu:nu + nsl]]))
    return float(np.mean(steps)), float(np.max(steps)), tuple(map(np.array, (F, BU, BL)))


def _mpc_host(plant, args, tmp: Path) -> None:
    """Host step of the MPC + KF: the DAQP export (native loop and through cffi, the rig
    loop's path), the OSQP-codegen export, maglab's Python runtime (DAQP backend) and, as the
    limit, DAQP's own solve time inside that runtime (its C timer): the QP alone."""
    from maglab.export.host import HostController

    print("\nhost step MPC + KF (inteco rig, Nc = 10, 1000 samples of the square run):")
    for N in (int(v) for v in args.mpc_horizons.split(",") if v.strip()):
        opts = {} if N == 100 else {"horizon": N, "control_horizon": min(N, 10)}
        ctrl, est = design_controller("mpc", plant, **opts), design_estimator("kf", plant)
        Y, R = _record(plant, ctrl, est, 1000)
        ex = export_c(ctrl, est, prefix=f"mpc{N}")
        t0 = time.perf_counter()
        host = HostController(ex, compile_shared(ex, tmp / f"mpc{N}-so"))
        t_build = time.perf_counter() - t0
        mean, p999, worst = _step_times(ex, Y, R, tmp / f"mpc{N}-native", reps=20)
        host.run(Y, R)
        t0 = time.perf_counter()
        host.run(Y, R)
        cffi_us = (time.perf_counter() - t0) / len(R) * 1e6
        py_mean, py_worst, qps = _runtime_times(ctrl, est, Y, R)
        lim, lim_p999, _ = _step_times(ex, Y, R, tmp / f"mpc{N}-limit", reps=20, qps=qps)
        osqp = export_c(ctrl, est, prefix=f"osqp{N}", qp_solver="osqp")
        o_mean, _, o_worst = _step_times(osqp, Y[:100], R[:100], tmp / f"osqp{N}-native",
                                         reps=1)
        print(f"  N = {N:3d}: DAQP export {mean / 1e3:.2f} us (p99.9 {p999 / 1e3:.1f} us, worst "
              f"{worst / 1e3:.0f} us; through cffi {cffi_us:.2f} us; build {t_build:.1f} s) | "
              f"limit: DAQP's update + solve alone on the runtime's QPs {lim / 1e3:.2f} us "
              f"(p99.9 {lim_p999 / 1e3:.1f} us) | OSQP-codegen export {o_mean / 1e3:.0f} us "
              f"(worst {o_worst / 1e3:.0f} us, 100 steps, one pass) | Python runtime (DAQP) "
              f"{py_mean * 1e6:.0f} us (worst {py_worst * 1e6:.0f} us) -> export/limit "
              f"{mean / lim:.2f}, Python/export {py_mean * 1e9 / mean:.0f}x, OSQP/DAQP "
              f"{o_mean / mean:.0f}x; 1 kHz: {'holds' if p999 < 1e6 else 'misses'} at p99.9 "
              f"({p999 / 1e6:.3f} ms of 1 ms; worst {worst / 1e6:.3f} ms)", flush=True)


def _hand_code(ctrl, est):
    f, e = ctrl.linear_form(), est.linear_form()
    assert f.Ac.shape == (1, 1) and not np.any(f.Bs) and not np.any(f.Fc)
    sub = {"@NX@": str(e.Ae.shape[0]), "@NP@": str(e.Le.shape[1]), "@NW@": str(f.Dc.shape[1]),
           "@AE@": _c_list(e.Ae), "@BE@": _c_list(e.Be[:, 0]), "@LE@": _c_list(e.Le),
           "@CE@": _c_list(e.ce), "@CC@": repr(float(f.Cc[0, 0])), "@DC@": _c_list(f.Dc[0]),
           "@BC@": _c_list(f.Bc[0]), "@W0@": _c_list(f.w0), "@U0@": repr(float(f.u0[0])),
           "@AC@": repr(float(f.Ac[0, 0])), "@WU@": "1" if f.windup[0] else "0"}
    text = _HAND
    for k, v in sub.items():
        text = text.replace(k, v)
    return text


def _record(plant, ctrl, est, steps):
    tr = simulate(plant, ClosedLoop(controller=ctrl, estimator=est), reference_by_name("square"),
                  duration=steps * ctrl.Ts, rng=np.random.default_rng(5), engine="python")
    names, *_ = measurement_routing(ctrl, est)
    return tr.measurements[:, [list(tr.output_names).index(n) for n in names]], tr.reference


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--no-embedded", action="store_true")
    ap.add_argument("--mpc-steps", type=int, default=20,
                    help="MPC steps on the emulators (DAQP: ~1e7 instructions per step at "
                         "N = 100 in soft double)")
    ap.add_argument("--mpc-horizons", default="100,20,10",
                    help="MPC + KF horizons N for the embedded table (100: the rig's design, "
                         "Nc = 10 for all)")
    ap.add_argument("--only-mpc", action="store_true", help="the MPC rows of the table only")
    ap.add_argument("--mpc-host", action="store_true",
                    help="only the MPC + KF host step (DAQP export, OSQP export, runtime)")
    args = ap.parse_args()
    plant = get_plant("inteco-rig")
    lqi, kf = design_controller("lqi", plant), design_estimator("kf", plant)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.mpc_host:
            _mpc_host(plant, args, tmp)
            return
        if args.only_mpc:
            _embedded(plant, args, tmp, mpc_only=True)
            return
        Y, R = _record(plant, lqi, kf, 1000)
        t0 = time.perf_counter()
        ex = export_c(lqi, kf, prefix="lqi_kf")
        t1 = time.perf_counter()
        lib = compile_shared(ex, tmp / "so")
        t2 = time.perf_counter()
        print(f"export LQI + KF: {(t1 - t0) * 1e3:.1f} ms, compile (cc -O2, shared): "
              f"{(t2 - t1) * 1e3:.0f} ms")
        ns_c = _native_ns(ex, Y, R, tmp / "native")
        ns_hand = _native_ns(ex, Y, R, tmp / "hand", hand=_hand_code(lqi, kf))
        t0 = time.perf_counter()
        python_commands(lqi, kf, Y, R)
        ns_py = (time.perf_counter() - t0) / len(R) * 1e9
        from maglab.export.host import HostController

        host = HostController(ex, lib)
        host.run(Y, R)
        t0 = time.perf_counter()
        for _ in range(5):
            host.run(Y, R)
        ns_cffi = (time.perf_counter() - t0) / (5 * len(R)) * 1e9
        print(f"host step LQI + KF called from Python through cffi (HostController.step, the "
              f"rig loop's path): {ns_cffi / 1e3:.2f} us")
        print(f"host step LQI + KF: exported C {ns_c:.1f} ns | hand-written dense C loop "
              f"{ns_hand:.1f} ns (limit) | maglab Python runtime {ns_py / 1e3:.2f} us  "
              f"-> C/limit {ns_c / ns_hand:.2f}, Python/C {ns_py / ns_c:.0f}x")
        _mpc_host(plant, args, tmp)
        if args.no_embedded:
            return
        _embedded(plant, args, tmp)


#: ATmega328P (Arduino Uno, the MagnetoShield's board) and two 72 MHz Cortex-M parts: the M3
#: STM32F103RB, the M4F STM32F303RE (SRAM without the 16 KB CCM) [bytes]
BOARDS = {"avr": ("ATmega328P", 32 * 1024, 2 * 1024),
          "cortex-m3": ("STM32F103RB", 128 * 1024, 20 * 1024),
          "cortex-m4": ("STM32F303RE", 512 * 1024, 64 * 1024)}


def _fits(fp, target) -> str:
    name, flash, ram = BOARDS[target]
    need = fp.ram + fp.step_stack
    if fp.flash <= flash and need <= ram:
        return f"fits {name} ({fp.flash / 1024:.1f} KB flash, {need / 1024:.1f} KB RAM)"
    what = []
    if fp.flash > flash:
        what.append(f"{fp.flash / 1024:.1f} KB flash needed of {flash // 1024}")
    if need > ram:
        what.append(f"{need / 1024:.1f} KB RAM needed of {ram // 1024}")
    return f"does not fit {name}: {', '.join(what)}"


def _embedded(plant, args, tmp: Path, *, mpc_only: bool = False) -> None:
    from maglab.export.host import HostController
    from maglab.export.targets import footprint

    rows = []
    cases = [] if mpc_only else [("PID", "pid-antiwindup", "none", {}),
                                 ("LQI + KF", "lqi", "kf", {}),
                                 ("compensator", "compensator", "none", {}),
                                 ("RST", "rst", "none", {})]
    for N in (int(v) for v in args.mpc_horizons.split(",") if v.strip()):
        opts = {} if N == 100 else {"horizon": N, "control_horizon": min(N, 10)}
        for f32 in (False, True):
            cases.append((f"MPC + KF (N = {N}, Nc = {min(N, 10)}, DAQP, "
                          f"{'float32' if f32 else 'double'})", "mpc", "kf", opts, f32))
    from maglab.errors import DesignError, ParameterError

    for i, (label, cname, ename, opts, *prec) in enumerate(cases):
        ctrl, est = design_controller(cname, plant, **opts), design_estimator(ename, plant)
        case = f"{i}-{cname}"  # a folder (and so a library path) per case
        Yc, Rc = _record(plant, ctrl, est, args.mpc_steps if cname == "mpc" else args.steps)
        for target in ("avr", "cortex-m3", "cortex-m4"):
            if missing_tools(target):
                rows.append((label, target, None, "tools missing"))
                continue
            f32 = prec[0] if prec else True
            if cname == "mpc" and target == "avr" and not f32:
                continue  # avr-gcc's double is 32 bits: the float32 row is the AVR's
            try:
                ex = export_c(ctrl, est, prefix="ctl", float32=f32)
            except DesignError as exc:
                if target == "cortex-m3":  # one refusal line per design
                    rows.append((label, "all", None, f"refused: {exc}"))
                continue
            fp = footprint(ex, target=target, work_dir=tmp / f"fp-{case}-{target}")
            size = f"{_fits(fp, target)}; export {fp.flash} B flash, {fp.ram} B static RAM"
            uh = HostController(ex, compile_shared(ex, tmp / f"h-{case}-{target}")).run(Yc, Rc)
            try:
                run = run_on_target(ex, Yc, Rc, target=target,
                                    work_dir=tmp / f"{case}-{target}", timeout=3600)
            except ParameterError as exc:
                rows.append((label, target, None, f"refused: {exc}"))
                continue
            same = bool(np.array_equal(run.u, uh))
            dev = float(np.max(np.abs(run.u - uh)))
            rows.append((label, target, run, f"{'float' if f32 else 'double'}, "
                         f"{'bit-exact' if same else f'max |u - u_host| = {dev:.2g}'} vs host "
                         f"({len(Rc)} steps); {size}"))
    print()
    print("| design | target | per step | us/step | fits 1 ms | fits 2 ms | note |")
    print("|---|---|---|---|---|---|---|")
    for label, target, run, note in rows:
        if run is None:
            print(f"| {label} | {target} | - | - | - | - | {note} |")
            continue
        unit = "cycles" if run.counts == "cycles" else "instr."
        clock = "16 MHz" if target == "avr" else "72 MHz"
        print(f"| {label} | {target} | {run.per_step:.4g} {unit} | {run.us_per_step:.4g} "
              f"@ {clock} | {'yes' if run.us_per_step < 1000 else 'no'} | "
              f"{'yes' if run.us_per_step < 2000 else 'no'} | {note} |", flush=True)

if __name__ == "__main__":
    main()
