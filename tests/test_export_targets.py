"""The exported C on microcontrollers (issue 16): cross-compiled for the ATmega328P (avr-gcc,
run on simavr at 16 MHz) and Cortex-M3/M4 (arm-none-eabi-gcc, run on qemu's mps2-an385 /
mps2-an386 with semihosting), driven with a recorded closed-loop run; each target's commands
equal the host build's on the same inputs (bit for bit: the same IEEE operations in the same
order, no fused multiply-adds), and the run reports its cycles (AVR) or instructions
(Cortex-M, qemu -icount) per step. MPC + KF (DAQP's C library, double and float32) runs on the M4F
bit for bit with the host; the AVR refuses it (its RAM).

The toolchains come from Debian (``.ci/run`` installs them as root); a test skips only when
it is not root and the tools are missing, and says so.
"""

import os

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.experiments.designs import design_controller, design_estimator
from maglab.export import export_c, measurement_routing
from maglab.export.host import HostController, compile_shared
from maglab.export.targets import DEBIAN_PACKAGES, footprint, missing_tools, run_on_target
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, reference_by_name, simulate

STEPS = 200


def _require(target):
    missing = missing_tools(target)
    if not missing:
        return
    message = (f"{', '.join(missing)} not installed (apt-get install "
               f"{' '.join(DEBIAN_PACKAGES)}; .ci/run does it as root)")
    if os.geteuid() == 0:
        pytest.fail(message)  # CI runs as root and must have them
    pytest.skip(f"not root and {message}")


DESIGNS = [("pid-antiwindup", "none"), ("lqi", "kf"), ("compensator", "none"), ("rst", "none")]


@pytest.fixture(scope="module")
def recorded():
    plant = get_plant("inteco-rig")
    out = {}
    for cname, ename in DESIGNS:
        ctrl, est = design_controller(cname, plant), design_estimator(ename, plant)
        tr = simulate(plant, ClosedLoop(controller=ctrl, estimator=est),
                      reference_by_name("square"), duration=STEPS * ctrl.Ts,
                      rng=np.random.default_rng(5), engine="python")
        names, *_ = measurement_routing(ctrl, est)
        Y = tr.measurements[:, [list(tr.output_names).index(n) for n in names]]
        out[cname] = (ctrl, est, Y, tr.reference)
    return out


@pytest.mark.parametrize("target", ["avr", "cortex-m3", "cortex-m4"])
@pytest.mark.parametrize("cname", [c for c, _ in DESIGNS])
def test_target_matches_the_host(target, cname, recorded, tmp_path):
    _require(target)
    ctrl, est, Y, R = recorded[cname]
    ex = export_c(ctrl, est, prefix="ctl", float32=True)
    host = HostController(ex, compile_shared(ex, tmp_path / "host")).run(Y, R)
    run = run_on_target(ex, Y, R, target=target, work_dir=tmp_path / target)
    np.testing.assert_array_equal(run.u, host)
    assert run.per_step > 10 and np.isfinite(run.us_per_step)
    if target == "avr":
        assert run.max_step >= run.per_step and run.sizes["data"] + run.sizes["bss"] < 2048


def test_double_on_cortex_m3_matches_the_host(recorded, tmp_path):
    _require("cortex-m3")
    ctrl, est, Y, R = recorded["lqi"]
    ex = export_c(ctrl, est, prefix="ctl")
    host = HostController(ex, compile_shared(ex, tmp_path / "host")).run(Y, R)
    run = run_on_target(ex, Y, R, target="cortex-m3", work_dir=tmp_path / "m3")
    np.testing.assert_array_equal(run.u, host)


def test_avr_refuses_double():
    from maglab.errors import ParameterError

    plant = get_plant("inteco-rig")
    ex = export_c(design_controller("pid", plant))
    with pytest.raises(ParameterError, match="32 bits"):
        run_on_target(ex, np.zeros((2, 1)), np.zeros(2), target="avr")


def test_mpc_on_cortex_m4_is_the_host_s(tmp_path):
    """MPC + KF through DAQP's C library (N = 10, Nc = 10) on the M4F, in double (soft) and
    in float32 (its FPU): the host's commands to 1e-9 of the range (measured: bit for bit in
    both), tens of thousands of instructions per step (measured 2.7e5 double, 2.4e4 float32
    over 20 steps), and DAQP's workspace as the export's static RAM; the AVR refuses it in
    one line, from the export's own sizes (no MPC size fits its 2 KiB of RAM)."""
    _require("cortex-m4")
    plant = get_plant("inteco-rig")
    ctrl = design_controller("mpc", plant, horizon=10, control_horizon=10)
    est = design_estimator("kf", plant)
    tr = simulate(plant, ClosedLoop(controller=ctrl, estimator=est), reference_by_name("square"),
                  duration=8 * ctrl.Ts, rng=np.random.default_rng(5), engine="python")
    names, *_ = measurement_routing(ctrl, est)
    Y = tr.measurements[:, [list(tr.output_names).index(n) for n in names]]
    span = float(np.max(ctrl.u_max - ctrl.u_min))
    per_step = {}
    for f32 in (False, True):
        ex = export_c(ctrl, est, prefix="ctl", float32=f32)
        tag = "f32" if f32 else "f64"
        host = HostController(ex, compile_shared(ex, tmp_path / f"host-{tag}")).run(
            Y, tr.reference)
        run = run_on_target(ex, Y, tr.reference, target="cortex-m4",
                            work_dir=tmp_path / f"m4-{tag}")
        np.testing.assert_allclose(run.u, host, rtol=0, atol=1e-9 * span)
        per_step[f32] = run.per_step
    assert 1e4 < per_step[True] < per_step[False] < 2e6
    fp = footprint(ex, target="cortex-m4", work_dir=tmp_path / "fp")
    assert fp.ram > 2048 and fp.bss >= fp.ram - fp.data  # DAQP's static workspace
    _require("avr")
    with pytest.raises(ParameterError, match="does not fit the ATmega328P"):
        run_on_target(ex, Y, tr.reference, target="avr", work_dir=tmp_path / "avr")


def test_a_linear_export_has_no_static_ram(tmp_path):
    """``footprint``: a linear export's objects hold code and constants only (its state is
    the caller's ``NAME_t``)."""
    if missing_tools("avr"):
        _require("avr")
    plant = get_plant("inteco-rig")
    ex = export_c(design_controller("pid-antiwindup", plant), prefix="ctl", float32=True)
    fp = footprint(ex, target="avr", work_dir=tmp_path)
    assert fp.text > 100 and fp.bss == 0 and fp.data == 0 and fp.step_stack > 0
