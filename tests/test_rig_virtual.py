"""The virtual rig's model (in-process): sensor chain, PWM quantization, hand release,
watchdog, faults."""

import math

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.plants import get_plant
from maglab.rig import protocol as P
from maglab.rig.faults import parse_faults
from maglab.rig.io import open_rig
from maglab.rig.virtual import PWM_RESOLUTION, VirtualRig, _FastSensors
from maglab.sim import default_sensors


def test_fast_sensor_chain_equals_the_simulators():
    plant = get_plant("inteco-rig")
    sensors = default_sensors(plant, noise=True)
    fast = _FastSensors.of(plant, sensors)
    assert fast is not None
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    for z in (0.001, 0.010, 0.0199, 0.025):  # 0.025: past the sensor's 20 mm saturation
        x = np.array([z, 0.1, 0.9])
        np.testing.assert_array_equal(fast.measure(x, r1),
                                      sensors.measure(plant.h(x, np.zeros(1)), r2))


def test_hand_release_pwm_and_watchdog():
    rig = VirtualRig(get_plant("inteco-rig"), seed=1, watchdog_periods=5)
    rig.warm_up()
    rig.hello(0.0)
    y, status, _ = rig.sample(0.05)
    assert abs(y[0] - 0.010) < 2e-4  # held by the hand until the first command
    assert status == 0
    rig.command(0.05, [0.3 + 0.3 * PWM_RESOLUTION], enable=True)
    assert rig.u[0] == pytest.approx(round(0.3 / PWM_RESOLUTION + 0.3) * PWM_RESOLUTION)
    _, status, _ = rig.sample(0.052)
    assert status & P.ST_ACTUATOR_ON
    rig.check_watchdog(0.0571)  # 5 periods and a bit without a command
    _, status, _ = rig.sample(0.058)
    assert status & P.ST_WATCHDOG and not status & P.ST_ACTUATOR_ON
    assert rig.u[0] == pytest.approx(0.3 + 0.3 * PWM_RESOLUTION, abs=PWM_RESOLUTION)
    rig.sample(0.6)  # the actuator is off: the hand lets go at 0.35 s, the ball falls
    assert rig.x[0] == pytest.approx(rig.hi)
    rig.command(0.6, [0.5], enable=True)  # ignored until re-armed
    assert rig.status & P.ST_WATCHDOG


def test_in_process_backend():
    rig = open_rig("virtual:inteco-rig")
    info = rig.open()
    assert [s.name for s in info.signals] == ["z", "I1", "U1"]
    assert info.period == pytest.approx(1e-3)
    assert rig.read(0.001)
    rig.write([0.4])
    rig.safe_stop()
    assert rig.rig.stopped


def test_fault_specs():
    f = parse_faults(["sensor-stuck@1.5s", "sensor-nan@2", "drop=5%", "delay=3ms",
                      "reorder=10%", "disconnect@4s", "force-kick=0.5@1s"])
    assert (f.sensor_stuck, f.sensor_nan, f.drop, f.delay, f.reorder, f.disconnect) == (
        1.5, 2.0, 0.05, pytest.approx(0.003), 0.10, 4.0)
    assert f.force_kick == (0.5, 1.0)
    with pytest.raises(ParameterError, match="unknown fault 'melt@1s'; allowed"):
        parse_faults(["melt@1s"])
    with pytest.raises(ParameterError, match="0..100%"):
        parse_faults(["drop=150%"])


def test_stuck_and_nan_faults_act_on_the_position():
    rig = VirtualRig(get_plant("inteco-rig"), seed=2,
                     faults=parse_faults(["sensor-stuck@0.01", "sensor-nan@0.03"]))
    rig.hello(0.0)
    rig.command(0.0, [0.3], enable=True)
    a = rig.sample(0.011)[0][0]
    b = rig.sample(0.02)[0][0]
    assert a == b
    assert math.isnan(rig.sample(0.031)[0][0])


def test_a_udp_address_that_cannot_be_used_is_named(capsys):
    """An address the host cannot send to (``rig run --rig``: the broadcast address, refused
    by the kernel without a name lookup) or not of this machine (``rig virtual --listen``):
    one line naming the URL, exit 2, not the socket's bare error."""
    from maglab.cli import main

    assert main(["rig", "run", "--rig", "udp://255.255.255.255:5005",
                 "--duration", "1s"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("maglab: error: udp://255.255.255.255:5005: cannot reach it")
    assert len(err.splitlines()) == 1
    assert main(["rig", "virtual", "inteco-rig", "--listen", "udp://192.0.2.1:5005"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("maglab: error: udp://192.0.2.1:5005: cannot listen on it")
