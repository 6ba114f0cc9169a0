"""Conformance of ``maglab export c`` (issue 16): every design of the conformance list,
exported to C, compiled with the system C compiler, loaded with cffi and driven with the
measurements of recorded closed-loop runs, gives maglab's Python runtime's commands.

Criteria (the issue's): double within 1e-12 relative, float32 within 1e-4 of the command range.
"Relative" is taken per sample against ``max(|u|, command range)``: a command crossing zero
has no relative error of its own. The recorded runs are each design's own closed-loop run
(maglab simulate, Python engine, the square reference: the commands saturate) for the
conformance list and the standard designs of each preset, and the rig's own logs
(``closed-loop/step/*.mat``: z, I1 and the reference at 1 ms, the liftoff from the platform
included) for the designs that ran on the rig.

Known limit: the sinusoidal RST in double (see ``_DOUBLE_RTOL``). float32 RST conforms through
the modal realization of the float32 export (``maglab.export.modal``); in the form's own
coordinates it was 1.6e-3 (RST) and 0.59 (sinusoidal RST) of the range off (measured).
"""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from maglab.experiments.designs import design_controller, design_estimator
from maglab.export import export_c, measurement_routing
from maglab.export.host import HostController, compile_many, compile_shared
from maglab.export.reference import python_commands
from maglab.ident.data import load_logouts
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, reference_by_name, simulate
from maglab.sim.verdict import LOSS_STATUSES
from shared_paths import DATA, needs_data

try:  # the shared conformance list (tests/control_designs.py since the architecture issue)
    from control_designs import NAMES, designs
except ImportError:  # before it: the controller conformance test's own list
    from test_control_conformance import NAMES, designs

LOGS = Path(DATA) / "closed-loop" / "step" if DATA is not None else None
SAMPLES = 5000  # 5 s of each log: liftoff from the platform (saturated), settling, a step


def _rel_error(uc, up, ctrl):
    span = float(np.max(np.asarray(ctrl.u_max) - np.asarray(ctrl.u_min)))
    return float(np.max(np.abs(uc - up) / np.maximum(np.abs(up), span))), span


def _own_run(plant, ctrl, est=None, *, references=("square", "step"), duration=1.5):
    """The design's own closed-loop run (maglab simulate, Python engine): its measurements
    are what the export is driven with. The square wave saturates the input; a design that
    loses the ball on it (plain PID, pole placement, RST: 70-90 % saturated) runs the step."""
    for reference in references:
        r0 = equilibrium(plant, position=float(reference_by_name(reference)(0.0))).x
        tr = simulate(plant, ClosedLoop(controller=ctrl, estimator=est),
                      reference_by_name(reference), duration=duration,
                      rng=np.random.default_rng(7), engine="python", x0=r0)
        if tr.status not in LOSS_STATUSES:  # kept the ball (a 1.5 s run need not settle)
            break
    assert tr.status not in LOSS_STATUSES, tr.status
    names, *_ = measurement_routing(ctrl, est)
    if est is None and ctrl.needs == "state":
        return tr.states, tr.reference
    return tr.measurements[:, [list(tr.output_names).index(n) for n in names]], tr.reference


@pytest.fixture(scope="module")
def conformance_list():
    plant = get_plant("inteco-rig")
    model = linearize(plant, equilibrium(plant, z=0.010))
    lo, hi = plant.input_bounds
    return {name: (ctrl, *_own_run(plant, ctrl))
            for name, ctrl in designs(model, {"u_min": lo, "u_max": hi}).items()}


@pytest.fixture(scope="module", params=[False, True], ids=["double", "float32"])
def compiled_list(request, conformance_list, tmp_path_factory):
    f32 = request.param
    exports = {name: export_c(ctrl, prefix=f"c_{name.replace('-', '_')}", float32=f32)
               for name, (ctrl, *_) in conformance_list.items()}
    lib = compile_many(exports.values(), tmp_path_factory.mktemp("conf"))
    return f32, {name: HostController(ex, lib) for name, ex in exports.items()}


#: double criterion per design: 1e-12, except the sinusoidal RST whose 17-state history
#: realization has undamped internal modes (the disturbance model's poles on the unit circle)
#: and cancels terms of ~9e3: there maglab's own Python step and the same form evaluated with
#: numpy already differ by 5.4e-9 on this run (measured), so no C can be closer than that.
_DOUBLE_RTOL = {"rst-sinusoidal": 1e-8}


def test_every_design_of_the_conformance_list_is_exported(conformance_list):
    assert sorted(conformance_list) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_conformance_list(name, conformance_list, compiled_list):
    f32, hosts = compiled_list
    ctrl, Y, R = conformance_list[name]
    up = python_commands(ctrl, None, Y, R)
    uc = hosts[name].run(Y, R)
    rel, span = _rel_error(uc, up, ctrl)
    assert np.all(np.isfinite(uc))
    if f32:
        assert np.max(np.abs(uc - up)) <= 1e-4 * span
    else:
        assert rel <= _DOUBLE_RTOL.get(name, 1e-12), f"{name}: C vs Python relative {rel:.3g}"


RIG_DESIGNS = [("lqi-kf.mat", "lqi", "kf"), ("pid_anti_windup-kf.mat", "pid-antiwindup", "kf"),
               ("pid_gain_scheduling-kf.mat", "pid-scheduled", "kf")]


@needs_data
@pytest.mark.parametrize("log, cname, ename", RIG_DESIGNS)
def test_rig_logs_drive_their_designs(log, cname, ename, tmp_path):
    """The rig's own records (z, I1, r at 1 ms) drive the design that ran them."""
    s = load_logouts(LOGS / log).signals
    plant = get_plant("inteco-rig")
    ctrl, est = design_controller(cname, plant), design_estimator(ename, plant)
    Y = np.column_stack([s["z"][:SAMPLES], s["I1"][:SAMPLES]])
    R = s["r"][:SAMPLES]
    exports = [export_c(ctrl, est, prefix="rig_d"), export_c(ctrl, est, prefix="rig_f",
                                                             float32=True)]
    lib = compile_many(exports, tmp_path)
    up = python_commands(ctrl, est, Y, R)
    assert np.any(up >= ctrl.u_max)  # the liftoff saturates: the anti-windup acts
    rel, span = _rel_error(HostController(exports[0], lib).run(Y, R), up, ctrl)
    assert rel <= 1e-12
    assert np.max(np.abs(HostController(exports[1], lib).run(Y, R) - up)) <= 1e-4 * span


STANDARD = [  # (preset, controller, estimator): the standard designs with their estimators
    ("inteco-rig", "pid-antiwindup", "kf"),
    ("inteco-rig", "pid-scheduled", "kf"),
    ("inteco-rig", "lqi", "kf"),
    ("inteco-rig", "lqr-tracking", "luenberger"),
    ("inteco-rig", "lqi", "diff"),
    ("inteco-rig", "lqr", "low-pass"),
    ("agh", "pid-antiwindup", "none"),
    ("agh", "rst", "none"),
    ("agh", "compensator", "none"),
    ("agh", "lqi", "kf"),
    ("manna", "lqr", "luenberger"),
    ("manna", "lqi", "kf"),
]


@pytest.fixture(scope="module")
def standard_runs(tmp_path_factory):
    runs, exports = {}, []
    for i, (preset, cname, ename) in enumerate(STANDARD):
        plant = get_plant(preset)
        ctrl, est = design_controller(cname, plant), design_estimator(ename, plant)
        Y, R = _own_run(plant, ctrl, est)
        pair = [export_c(ctrl, est, prefix=f"s{i}_d"), export_c(ctrl, est, prefix=f"s{i}_f",
                                                                 float32=True)]
        exports += pair
        runs[(preset, cname, ename)] = (ctrl, est, Y, R, pair)
    lib = compile_many(exports, tmp_path_factory.mktemp("std"))
    return {key: (ctrl, est, Y, R, [HostController(ex, lib) for ex in pair])
            for key, (ctrl, est, Y, R, pair) in runs.items()}


@pytest.mark.parametrize("case", STANDARD, ids=["-".join(c) for c in STANDARD])
def test_standard_designs_with_estimators(case, standard_runs):
    ctrl, est, Y, R, (host_d, host_f) = standard_runs[case]
    up = python_commands(ctrl, est, Y, R)
    rel, span = _rel_error(host_d.run(Y, R), up, ctrl)
    assert rel <= 1e-12
    assert np.max(np.abs(host_f.run(Y, R) - up)) <= 1e-4 * span


def _cli(capsys, tmp_path, *args):
    """``maglab ARGS`` in-process (the console script's own ``main``), run in ``tmp_path``."""
    import os

    from maglab.cli.main import main

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        code = main(list(args))
    finally:
        os.chdir(cwd)
    out = capsys.readouterr()
    return code, out.out, out.err


@needs_data
def test_cli_export_of_saved_designs_runs_like_the_loaded_design(tmp_path, capsys):
    """`maglab design ... --save`, `maglab export c`, compile, drive with the rig log."""
    def run(*args):
        code, out, err = _cli(capsys, tmp_path, *args)
        assert code == 0, err
        return out

    run("design", "lqi", "inteco-rig", "--Ts", "1ms", "--save", "lqi.toml")
    run("design", "kalman", "inteco-rig", "--Ts", "1ms", "--outputs", "z,I1", "--Q", "10,10",
        "--R", "7.254756e-10,4.207942e-05", "--G", "0,0;1,0;0,1", "--save", "kf.toml")
    out = json.loads(run("export", "c", "--controller", "lqi.toml", "--estimator", "kf.toml",
                         "--out", "c", "--prefix", "lqi_kf", "--json"))
    assert out["files"] == ["c/lqi_kf.h", "c/lqi_kf.c"] and out["measurements"] == ["z", "I1"]
    header = (tmp_path / "c" / "lqi_kf.h").read_text()
    for decl in ("void lqi_kf_init(lqi_kf_t *c);",
                 "void lqi_kf_step(lqi_kf_t *c, const double *y, double reference, double *u);",
                 "#define LQI_KF_N_MEASUREMENTS 2", "#define LQI_KF_TS 0.001", "sha256"):
        assert decl in header
    source = (tmp_path / "c" / "lqi_kf.c").read_text()
    assert "malloc" not in source and "#include <" not in source  # no library needed

    from maglab.control import io

    load_estimator = getattr(io, "load_estimator", io.load_controller)
    ctrl, est = io.load_controller(tmp_path / "lqi.toml"), load_estimator(tmp_path / "kf.toml")
    ex = export_c(ctrl, est, prefix="lqi_kf")
    assert ex.files["lqi_kf.c"].split("*/", 2)[-1] == source.split("*/", 2)[-1]  # same code
    host = HostController(ex, compile_shared(ex, tmp_path / "build"))
    s = load_logouts(LOGS / "lqi-kf.mat").signals
    Y, R = np.column_stack([s["z"][:SAMPLES], s["I1"][:SAMPLES]]), s["r"][:SAMPLES]
    up = python_commands(ctrl, est, Y, R)
    rel, _ = _rel_error(host.run(Y, R), up, ctrl)
    assert rel <= 1e-12


def test_cli_errors_are_one_line(tmp_path, capsys):
    code, _, err = _cli(capsys, tmp_path, "export", "c", "--controller", "missing.toml",
                        "--out", "c")
    assert code == 2 and "missing.toml" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "bad.toml").write_text("not toml [")
    code, _, err = _cli(capsys, tmp_path, "export", "c", "--controller", "bad.toml", "--out", ".")
    assert code == 2 and "not valid TOML" in err and len(err.strip().splitlines()) == 1
    from maglab.control import save_controller

    save_controller(design_controller("pid", get_plant("inteco-rig")), tmp_path / "pid.toml")
    code, _, err = _cli(capsys, tmp_path, "export", "c", "--controller", "pid.toml", "--out", ".",
                        "--prefix", "9bad")
    assert code == 2 and "--prefix must be a C identifier" in err
    # an output never overwrites an input
    code, _, err = _cli(capsys, tmp_path, "export", "c", "--controller", "pid.c", "--out", ".",
                        "--prefix", "pid")
    assert code == 2
    (tmp_path / "pid.c").write_text("keep me")
    code, _, err = _cli(capsys, tmp_path, "export", "c", "--controller", "pid.toml", "--out", ".",
                        "--prefix", "pid")
    assert code == 0  # pid.c is not an input here: it is replaced by the export
    import shutil

    shutil.copy(tmp_path / "pid.toml", tmp_path / "x.c")
    code, _, err = _cli(capsys, tmp_path, "export", "c", "--controller", "x.c", "--out", ".",
                        "--prefix", "x")
    assert code == 2 and "overwrite the input" in err
    assert (tmp_path / "x.c").read_text() == (tmp_path / "pid.toml").read_text()


def test_estimators_that_are_not_affine_are_refused():
    from maglab.errors import DesignError

    plant = get_plant("inteco-rig")
    with pytest.raises(DesignError, match="not an affine estimator"):
        export_c(design_controller("lqi", plant), design_estimator("ekf", plant))


@pytest.fixture(scope="module")
def mpc_kf_run():
    """The inteco-rig MPC + KF (its default design: N = 100, Nc = 10, DAQP at runtime) and
    0.6 s of its own closed-loop run (the square reference: the input bounds are active)."""
    plant = get_plant("inteco-rig")
    ctrl, est = design_controller("mpc", plant), design_estimator("kf", plant)
    Y, R = _own_run(plant, ctrl, est, duration=0.6)
    return ctrl, est, Y, R


def test_mpc_through_daqp(tmp_path, mpc_kf_run):
    """MPC + KF through DAQP's C library (the default): the runtime's QP (condensed, soft
    state rows, DAQP's warm start and maglab's polish) solved by the same C code, so the
    commands are the runtime's to 1e-9 relative (measured 8.8e-12 on this run); DAQP's
    licence travels with its sources; float32 is refused with its measured reason at this
    horizon (cond 5.1e5: DAQP cycles in float32)."""
    from maglab.errors import DesignError

    ctrl, est, Y, R = mpc_kf_run
    ex = export_c(ctrl, est, prefix="mpc_kf")
    assert ex.kind == "mpc" and ex.info["qp_solver"] == "daqp"
    assert "MIT License" in ex.files["mpc_kf_daqp/LICENSE"]
    assert "daqp_solve(&res, &mpc_kf_daqp_work);" in ex.files["mpc_kf.c"]
    assert set(ex.library_sources) <= set(ex.sources) and len(ex.library_sources) >= 5
    host = HostController(ex, compile_shared(ex, tmp_path))
    up = python_commands(ctrl, est, Y, R)
    assert np.any(up >= ctrl.u_max) and np.any(up <= ctrl.u_min)  # constraints active
    err, _ = _rel_error(host.run(Y, R), up, ctrl)
    assert err <= 1e-9, err
    with pytest.raises(DesignError, match="float32 is refused.*condition number"):
        export_c(ctrl, est, prefix="mpc_f", float32=True)


def test_mpc_float32_through_daqp(tmp_path):
    """float32 MPC + KF (N = 20, Nc = 10: DAQP compiled with DAQP_SINGLE_PRECISION) within
    1e-4 of the command range of the double runtime (measured 5.8e-5)."""
    plant = get_plant("inteco-rig")
    ctrl = design_controller("mpc", plant, horizon=20, control_horizon=10)
    est = design_estimator("kf", plant)
    Y, R = _own_run(plant, ctrl, est, duration=0.6)
    ex = export_c(ctrl, est, prefix="mpc_f", float32=True)
    assert ex.defines == ("DAQP_SINGLE_PRECISION",)
    host = HostController(ex, compile_shared(ex, tmp_path))
    up = python_commands(ctrl, est, Y, R)
    span = float(np.max(ctrl.u_max - ctrl.u_min))
    assert np.any(up >= ctrl.u_max) and np.any(up <= ctrl.u_min)
    assert np.max(np.abs(host.run(Y, R) - up)) <= 1e-4 * span


def test_mpc_through_osqp_codegen_stays_selectable(tmp_path, mpc_kf_run):
    """``qp_solver="osqp"``: OSQP's generated solver with maglab's step around it, set up on
    the controller's very QP. The ADMM iterates depend on rounding, so the criterion is the
    solver's accuracy: within 1e-3 of the command range (measured 5.2e-5, eps_abs = 1e-4
    in the scaled QP); float32 stays refused there (OSQP's dual-residual floor)."""
    from maglab.errors import DesignError

    ctrl, est, Y, R = mpc_kf_run
    ex = export_c(ctrl, est, prefix="mpc_kf", qp_solver="osqp")
    assert ex.kind == "mpc" and any(k.endswith("mpc_kf_osqp_workspace.c") for k in ex.files)
    assert "osqp_solve(&mpc_kf_osqp_solver);" in ex.files["mpc_kf.c"]
    host = HostController(ex, compile_shared(ex, tmp_path))
    up = python_commands(ctrl, est, Y, R)
    assert np.max(np.abs(host.run(Y, R) - up)) <= 1e-3 * float(np.max(ctrl.u_max - ctrl.u_min))
    with pytest.raises(DesignError, match="float32 with --qp-solver osqp is refused.*dual"):
        export_c(ctrl, est, prefix="mpc_f", float32=True, qp_solver="osqp")
    with pytest.raises(DesignError, match="--qp-solver must be one of daqp, osqp"):
        export_c(ctrl, est, prefix="mpc_q", qp_solver="quadprog")
    with pytest.raises(DesignError, match="applies to MPC only"):
        export_c(design_controller("lqi", get_plant("inteco-rig")), qp_solver="daqp")


def test_no_global_state_and_no_dynamic_memory(tmp_path):
    """Every symbol of a compiled export is code or read-only data (nm: T/t/R/r), and the
    only library call is none at all (no malloc, no printf)."""
    import shutil

    plant = get_plant("inteco-rig")
    for i, (c, e) in enumerate((("lqi", "kf"), ("pid-scheduled", "none"), ("rst", "none"))):
        ex = export_c(design_controller(c, plant), design_estimator(e, plant), prefix=f"g{i}")
        ex.write(tmp_path)
        obj = tmp_path / f"g{i}.o"
        subprocess.run(["cc", "-std=c99", "-O2", "-c", str(tmp_path / f"g{i}.c"), "-o",
                        str(obj)], check=True)
        nm = shutil.which("nm")
        assert nm is not None
        out = subprocess.run([nm, str(obj)], capture_output=True, text=True, check=True).stdout
        kinds = {line.split()[-2] for line in out.splitlines() if line.strip()}
        assert kinds <= {"T", "t", "R", "r"}, out  # no D/d/B/b (state), no U (library calls)


@pytest.mark.parametrize("variable", ["measurement", "reference"])
def test_scheduled_pid_with_a_linear_table(variable, tmp_path):
    """Seed 001 Table 6 as a linearly interpolated, end-clamped lookup (the conformance list
    has the spline schedules), with a derivative filter and back-calculation."""
    from maglab.control import scheduled_pid, table6_schedule

    plant = get_plant("inteco-rig")
    model = linearize(plant, equilibrium(plant, z=0.010))
    lo, hi = plant.input_bounds
    ctrl = scheduled_pid(model, schedule=table6_schedule(method="linear"), Ts=1e-3, tf=2e-3,
                         anti_windup="back-calculation", variable=variable, u_min=lo, u_max=hi)
    Y, R = _own_run(plant, ctrl)
    sched = Y[:, 0] if variable == "measurement" else R
    knots = np.asarray(ctrl.schedule.z)
    assert np.any((knots > sched.min()) & (knots < sched.max()))  # the run crosses a knot
    exports = [export_c(ctrl, prefix="t6d"), export_c(ctrl, prefix="t6f", float32=True)]
    assert "sched_kp_slope" in exports[0].files["t6d.c"]
    lib = compile_many(exports, tmp_path)
    up = python_commands(ctrl, None, Y, R)
    rel, span = _rel_error(HostController(exports[0], lib).run(Y, R), up, ctrl)
    assert rel <= 1e-12
    assert np.max(np.abs(HostController(exports[1], lib).run(Y, R) - up)) <= 1e-4 * span


def test_a_rebuild_in_the_same_folder_is_loaded_afresh(tmp_path):
    """The dynamic loader hands back an already loaded library for a path it has seen:
    ``compile_shared`` names every build anew, so two designs built into one folder under
    one prefix each run their own code."""
    plant = get_plant("inteco-rig")
    a, b = design_controller("pid", plant), design_controller("rst", plant)
    ea, eb = export_c(a, prefix="same", float32=True), export_c(b, prefix="same", float32=True)
    la, lb = compile_shared(ea, tmp_path), compile_shared(eb, tmp_path)
    assert la != lb
    ha, hb = HostController(ea, la), HostController(eb, lb)
    y, r = [0.0105], 0.010
    ua, ub = float(ha.step(y, r)[0]), float(hb.step(y, r)[0])
    assert ua != ub
    assert ub == pytest.approx(float(python_commands(b, None, np.array([y]), [r])[0, 0]),
                               abs=1e-6)


def test_the_daqp_mpc_export_allocates_nothing(tmp_path, mpc_kf_run):
    """DAQP's library links ``malloc`` (its own setup entry points), but the export never
    calls it: ``NAME_init`` wires DAQP's workspace to static arrays. Linked with every
    allocator call wrapped and counted (``ld --wrap``), 50 steps from ``init`` allocate
    nothing and give the commands of the cffi build."""
    from maglab.export.host import build_flags, c_compiler, library_objects

    ctrl, est, Y, R = mpc_kf_run
    ex = export_c(ctrl, est, prefix="mk")
    ex.write(tmp_path)
    K = 50
    rows = ", ".join("{" + ", ".join(repr(float(v)) for v in y) + "}" for y in Y[:K])
    (tmp_path / "main.c").write_text(f"""
#include <stdio.h>
#include <stddef.h>
#include "mk.h"
static int calls;
void *__real_malloc(size_t); void *__real_calloc(size_t, size_t);
void *__real_realloc(void *, size_t); void __real_free(void *);
void *__wrap_malloc(size_t n) {{ ++calls; return __real_malloc(n); }}
void *__wrap_calloc(size_t a, size_t b) {{ ++calls; return __real_calloc(a, b); }}
void *__wrap_realloc(void *p, size_t n) {{ ++calls; return __real_realloc(p, n); }}
void __wrap_free(void *p) {{ ++calls; __real_free(p); }}
static const double Y[{K}][{Y.shape[1]}] = {{{rows}}};
static const double R[{K}] = {{{", ".join(repr(float(r)) for r in R[:K])}}};
int main(void) {{
    mk_t c; double u[1];
    mk_init(&c);
    for (int k = 0; k < {K}; ++k) {{ mk_step(&c, Y[k], R[k], u); printf("%.17g\\n", u[0]); }}
    printf("calls %d\\n", calls);
    return 0;
}}
""")
    cc = c_compiler()
    flags = [*build_flags(ex), "-fPIC", f"-I{tmp_path / ex.include_dirs[0]}", f"-I{tmp_path}"]
    objs = library_objects(ex, tmp_path, cc, flags)  # the cached objects of compile_shared
    wrap = ",".join(f"--wrap={f}" for f in ("malloc", "calloc", "realloc", "free"))
    exe = tmp_path / "main"
    subprocess.run([cc, *flags, str(tmp_path / "main.c"), str(tmp_path / "mk.c"),
                    *map(str, objs), f"-Wl,{wrap}", "-o", str(exe), "-lm"], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert out[-2:] == ["calls", "0"]
    u = np.array([float(v) for v in out[:-2]])
    host = HostController(ex, compile_shared(ex, tmp_path / "so"))
    np.testing.assert_array_equal(u, host.run(Y[:K], R[:K])[:, 0])


def test_library_objects_are_cached_per_flags_and_text(tmp_path, monkeypatch):
    """``export.objcache``: a second build with the same compiler, flags (include folders
    aside: the headers' text counts) and source text reuses the objects; new flags or a new
    text build anew."""
    from maglab.export.host import c_compiler
    from maglab.export.objcache import cached_objects

    monkeypatch.setenv("MAGLAB_CACHE_DIR", str(tmp_path / "cache"))
    src = tmp_path / "a" / "lib.c"
    src.parent.mkdir()
    src.write_text("int lib_one(void) { return 1; }\n")
    cc = c_compiler()
    first = cached_objects(cc, ["-O2", f"-I{tmp_path / 'a'}"], [src])
    stamp = first[0].stat().st_mtime_ns
    other = tmp_path / "b" / "lib.c"  # the same text in another build folder
    other.parent.mkdir()
    other.write_text(src.read_text())
    again = cached_objects(cc, ["-O2", f"-I{tmp_path / 'b'}"], [other])
    assert again == first and again[0].stat().st_mtime_ns == stamp
    assert cached_objects(cc, ["-O1"], [src]) != first
    src.write_text("int lib_one(void) { return 2; }\n")
    assert cached_objects(cc, ["-O2"], [src])[0].parent != first[0].parent


@needs_data
def test_the_rig_s_mpc_log_drives_the_daqp_export(tmp_path, mpc_kf_run):
    """The rig's MPC + KF record (``mpc-kf.mat``: z, I1, r at 1 ms, 5 s from the platform)
    drives the rig's design exported through DAQP: the runtime's commands to 1e-9 relative
    (measured 2.0e-12; 31 % of the samples on a bound)."""
    ctrl, est, _, _ = mpc_kf_run
    s = load_logouts(LOGS / "mpc-kf.mat").signals
    Y = np.column_stack([s["z"][:SAMPLES], s["I1"][:SAMPLES]])
    R = s["r"][:SAMPLES]
    ex = export_c(ctrl, est, prefix="rig_mpc")
    up = python_commands(ctrl, est, Y, R)
    assert np.any(up >= ctrl.u_max)  # the liftoff saturates
    rel, _ = _rel_error(HostController(ex, compile_shared(ex, tmp_path)).run(Y, R), up, ctrl)
    assert rel <= 1e-9, rel
