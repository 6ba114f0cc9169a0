"""The safety rules one by one on synthetic samples, and the CLI's bad-input errors."""

import math

import numpy as np
import pytest

from maglab.plants import get_plant
from maglab.rig import protocol as P
from maglab.rig.io import RigInfo, SignalInfo
from maglab.rig.safety import Supervisor, limits_for

INFO = RigInfo(name="t", serial=0, period=1e-3, watchdog_periods=20, signals=(
    SignalInfo("z", "m", "measurement", 0.0, 0.020, 0.0, 0.0),
    SignalInfo("I1", "A", "measurement", -0.1, 3.2, 0.0, 0.0),
    SignalInfo("U1", "1", "command", 0.0, 1.0, 1 / 4096, 0.0)))


@pytest.fixture
def sup():
    return Supervisor(limits_for(get_plant("inteco-rig"), INFO), INFO, 1e-3)


def _noisy(k):
    return np.array([0.010 + 1e-5 * math.sin(k), 0.9])


def test_defaults_from_plant_and_table(sup):
    lim = sup.lim
    assert (lim.z_min, lim.z_max) == pytest.approx((0.0002, 0.0198))
    i_top = get_plant("inteco-rig").current_limits[1]
    assert lim.i_max == pytest.approx(1.1 * i_top)
    assert lim.i2t_limit == pytest.approx(2 * (i_top**2 - (0.6 * i_top) ** 2))


def test_quiet_levitation_trips_nothing(sup):
    for k in range(2000):
        assert sup.check_measurement(_noisy(k), P.ST_ACTUATOR_ON, 0) is None
        assert sup.check_command([0.4]) is None
        assert sup.check_timing(False) is None


@pytest.mark.parametrize("y,reason", [
    ([math.nan, 0.9], "sensor-non-finite"),
    ([0.010, math.inf], "sensor-non-finite"),
    ([0.025, 0.9], "sensor-out-of-range"),
])
def test_sensor_faults(sup, y, reason):
    assert sup.check_measurement(np.array(y), 1, 0) == reason


def _stuck_run(sup, commands):
    """The reasons of a run whose position reading moved once, then stands still,
    commanding ``commands``."""
    y = np.array([0.010, 0.9])
    sup.check_measurement(np.array([0.0101, 0.9]), 1, 0)
    reasons = []
    for u in commands:
        reasons.append(sup.check_measurement(y, 1, 0))
        sup.check_command([u])
    return reasons


def test_stuck_reading_trips_when_the_command_moves(sup):
    # the loop acts (the command drifts by 1e-3 of its range a sample), the reading does not
    reasons = _stuck_run(sup, 0.4 + 1e-3 * np.arange(60))
    assert reasons[49] is None and reasons[50] == "sensor-stuck"  # 50 repeats of the first
    assert "while command 0 moved" in sup.detail


def test_settled_loop_with_an_ideal_sensor_is_not_stuck():
    # an ideal (or quiet, below its step) sensor at rest and a command at rest: 5 s, no trip;
    # a command three steps away (more than two of its resolution): the next sample trips
    s = Supervisor(limits_for(get_plant("inteco-rig"), INFO), INFO, 1e-3)
    assert set(_stuck_run(s, [0.4] * 5000 + [0.4 + 3 / 4096])) == {None}
    assert s.check_measurement(np.array([0.010, 0.9]), 1, 0) == "sensor-stuck"


def test_a_reading_that_never_moved_since_the_start_is_not_judged():
    # the ball in the hand (or on its support) before release, read by an ideal sensor: the
    # same value while the command rises, not a fault; once it has moved, it is judged
    s = Supervisor(limits_for(get_plant("inteco-rig"), INFO), INFO, 1e-3)
    y = np.array([0.010, 0.9])
    for k in range(200):
        assert s.check_measurement(y, 1, 0) is None
        s.check_command([0.4 + 1e-3 * k])


def test_stuck_envelope_current_heating(sup):
    s2 = Supervisor(sup.lim, INFO, 1e-3)
    out = [s2.check_measurement(np.array([0.0199 + 1e-6 * (k % 2), 0.9]), 1, 0)
           for k in range(6)]
    assert out[:4] == [None] * 4 and out[4] == "envelope"  # 5 samples outside in a row
    s3 = Supervisor(sup.lim, INFO, 1e-3)
    assert s3.check_measurement(np.array([0.010, 3.0]), 1, 0) == "current-limit"
    s4 = Supervisor(sup.lim, INFO, 1e-3)
    hot = sup.lim.i_max / 1.1 * 0.999  # just under the limit: heats
    trip_at = None
    for k in range(5000):
        if s4.check_measurement(np.array([0.010 + 1e-6 * (k % 3), hot]), 1, 0):
            trip_at = k
            break
    assert s4.detail.startswith("I^2 t")
    # the budget is 2 s at the coil's maximum current
    assert trip_at == pytest.approx(2000, rel=0.01)


def test_link_rules(sup):
    assert sup.check_measurement(_noisy(0), P.ST_WATCHDOG, 0) == "rig-watchdog"
    s = Supervisor(sup.lim, INFO, 1e-3)
    assert [s.check_measurement(_noisy(k), 1, 1) for k in range(7)][-1] == "sequence-gap"
    s = Supervisor(sup.lim, INFO, 1e-3)
    assert [s.check_no_measurement() for _ in range(20)][-1] == "host-watchdog"
    s = Supervisor(sup.lim, INFO, 1e-3)
    assert [s.check_timing(True) for _ in range(10)][-1] == "overrun"
    assert s.check_command([math.nan]) == "command-limit"
    assert s.check_command([1.5]) == "command-limit"


def test_cli_bad_input_exits_2(capsys):
    from maglab.cli.main import main

    assert main(["rig", "run", "--rig", "tcp://1.2.3.4:5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown rig URL 'tcp://1.2.3.4:5'" in err
    assert main(["rig", "run", "--rig", "udp://127.0.0.1:9", "--controller", "nope"]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err
    assert main(["rig", "tune", "10.0.0.1:7700", "--stop"]) == 2
    assert "loopback only" in capsys.readouterr().err
    assert main(["rig", "tune", "127.0.0.1:9", "--redesign", "R"]) == 2
    assert "--redesign 'R': expected NAME=VALUE" in capsys.readouterr().err
    assert main(["rig", "tune", "127.0.0.1:9", "--redesign", "R=1", "--stop"]) == 2
    assert "exactly one of" in capsys.readouterr().err
    assert main(["rig", "virtual", "--fault", "melt@1s", "--pty"]) == 2
    assert "unknown fault" in capsys.readouterr().err


def test_a_command_at_a_float64_bound_passes_the_tables_float32_bound():
    """The signal table's bounds travel as float32: a design clipped at its plant's float64
    bound (AGH's 4.209169912781995) exceeds the table's 4.2091698646... by 5e-8 and rounds to
    it on the wire; `rig demo agh` tripped on it at its first saturation. One float32 step
    past the bound passes, a command beyond that still trips."""
    hi64 = get_plant("agh").input_bounds[1][0]
    hi32 = float(np.float32(hi64))
    assert hi64 > hi32 + 1e-9  # the case: the float64 clip is above the table's bound
    info = RigInfo(name="t", serial=0, period=1e-3, watchdog_periods=20, signals=(
        SignalInfo("x1", "m", "measurement", 0.0, 0.025, 0.0, 0.0),
        SignalInfo("x3", "A", "measurement", 0.0, 3.0, 0.0, 0.0),
        SignalInfo("u", "1", "command", 0.0, hi32, 0.0, 0.0)))
    sup = Supervisor(limits_for(get_plant("agh"), info), info, 2e-3)
    assert sup.check_command([hi64]) is None
    assert float(np.float32(hi64)) <= hi32  # what the rig receives is inside its range
    assert sup.check_command([hi32 * (1 + 2.0 ** -21)]) == "command-limit"
    assert sup.check_command([-1e-6]) == "command-limit"
