"""Honest verdicts (issue 14): a run is ``ok`` only when it levitates and tracks."""

import json

import numpy as np
import pytest

from maglab.cli import main
from maglab.errors import ParameterError
from maglab.experiments.designs import design_controller
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, default_sensors, reference_by_name, simulate
from maglab.sim.verdict import (
    DEFAULT_LIMITS,
    STATUSES,
    VerdictLimits,
    describe,
    judge,
    judged_window,
    parse_limits,
)

TS = 1e-3
T = np.arange(0, 4.0, TS)
STAIRS = np.where(T < 2.0, 0.010, 0.011)


def _judge(z, r=STAIRS, u=None, **kw):
    u = np.full((T.size, 1), 0.4) if u is None else u
    return judge(T, z, r, u, np.array([0.0]), np.array([1.0]), travel=0.036, **kw)


def test_window_cuts_at_jumps_and_waits_to_settle():
    w = judged_window(T, STAIRS, settle_time=1.0)
    assert [(a, b, h) for a, b, h in w.parts] == [(1000, 2000, True), (3000, 4000, True)]
    # a short segment is judged on its second half; a smooth sine is one moving segment
    sq = np.where(np.mod(T, 1.0) < 0.5, 0.010, 0.012)
    assert judged_window(T, sq, settle_time=0.4).parts[0] == (250, 500, True)
    assert judged_window(T, sq, settle_time=1.0).parts == ((1500, 4000, False),)  # moving
    sine = judged_window(T, 0.01 + 0.002 * np.sin(T), settle_time=1.0)
    assert sine.parts == ((1000, 4000, False),) and not sine.last_held
    # the rig's stepped sine (0.1 s holds): one moving segment after the first hold (the
    # start, a lift-off in the rig's logs, is not judged)
    held = 0.01 + 0.002 * np.sin(3.0 * np.floor(T / 0.1 + 1e-9) * 0.1)
    assert judged_window(T, held, settle_time=1.0).parts == ((1100, 4000, False),)


def test_each_status_and_the_numbers_that_decided():
    good = _judge(STAIRS + 1e-5 * np.sin(50 * T))
    assert good["status"] == "ok" and good["final_error_m"] == pytest.approx(0, abs=1e-5)
    assert good["window_s"] == pytest.approx(2.0)
    assert set(good["limits"]) >= {"final_error_m", "oscillation_m", "saturation_share"}
    # settles 1 mm short of the last step: final error 1 mm > 1 % of 36 mm
    short = _judge(np.where(T < 2.0, 0.010, 0.010))
    assert short["status"] == "not-tracking" and short["final_error_m"] == pytest.approx(1e-3)
    # a sustained 3 mm swing (> 5 % of 36 mm) at the set point
    swing = _judge(STAIRS + 1.5e-3 * np.sign(np.sin(40 * T)))
    assert swing["status"] == "limit-cycle" and swing["oscillation_m"] == pytest.approx(3e-3)
    # bang-bang: the input at both bounds 60 % of the time, position small swing
    bang = np.where(np.sin(200 * T) > 0.3, 1.0, 0.0)[:, None]
    cycle = _judge(STAIRS, u=bang)
    assert cycle["status"] == "limit-cycle" and cycle["bang_bang"]
    assert cycle["saturation_share"] > 0.5
    # at one bound: saturated
    held = _judge(STAIRS, u=np.ones((T.size, 1)))
    assert held["status"] == "saturated" and held["saturation_share"] == 1.0
    # the engine's loss statuses are kept
    assert _judge(STAIRS, base_status="levitation-lost")["status"] == "levitation-lost"
    assert {"ok", "not-tracking", "limit-cycle", "saturated", "diverged"} <= set(STATUSES)
    assert describe(swing).startswith("limit-cycle: final error")


def test_a_moving_reference_is_judged_on_its_tracking_window():
    r = 0.010 + 0.002 * np.sin(3 * T)
    lagging = _judge(0.010 + 0.002 * np.sin(3 * T - 0.1), r=r)
    assert lagging["status"] == "ok" and lagging["final_error_m"] is None
    assert lagging["tracking_error_m"] == pytest.approx(0.002 * 0.1 / np.sqrt(2), rel=0.05)
    flat = _judge(np.full(T.size, 0.010), r=r)  # ignores the sine: 1.4 mm RMS > 3 % of 36 mm
    assert flat["status"] == "not-tracking"
    loose = VerdictLimits(tracking_error=0.05)
    assert _judge(np.full(T.size, 0.010), r=r, limits=loose)["status"] == "ok"


def test_limits_are_checked_and_parsed():
    lim = parse_limits("final_error=2%,saturation=0.4,settle=0.5s")
    assert (lim.final_error, lim.saturation, lim.settle_time) == (0.02, 0.4, 0.5)
    assert lim.oscillation == DEFAULT_LIMITS.oscillation
    for bad in ("final=2%", "saturation=-1", "oscillation", "settle=fast"):
        with pytest.raises(ParameterError, match="--limits"):
            parse_limits(bad)
    with pytest.raises(ParameterError, match="saturation"):
        VerdictLimits(saturation=2.0)


def test_pid_gains_that_do_not_fit_are_a_limit_cycle_not_ok():
    """issue 14: the Inteco PID gains on the AGH rig bang the coil between its bounds (the
    old verdict: ok); the ball swings over the whole travel."""
    plant = get_plant("agh")
    pid = design_controller("pid", plant, kp=-150.0, ki=-4000.0, kd=-8.0)
    tr = simulate(plant, ClosedLoop(controller=pid, sensors=default_sensors(plant, noise=False)),
                  reference_by_name("stairs"), duration=4.0)
    v = tr.info["verdict"]
    assert tr.status == "limit-cycle" and v["status"] == "limit-cycle"
    assert v["bang_bang"] and v["saturation_share"] > 0.1
    assert v["oscillation_m"] > 10 * v["limits"]["oscillation_m"]


def test_simulate_command_says_not_tracking_for_manna_lqr(capsys):
    """issue 14: ``--plant manna --controller lqr`` ends 488 mm from the Inteco stairs (was
    ok; manna's own default reference is now its 500 mm design point, which it holds)."""
    code = main(["simulate", "--plant", "manna", "--controller", "lqr", "--reference", "stairs",
                 "--duration", "3s", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code in (0, None) and data["status"] == "not-tracking"
    v = data["verdict"]
    assert v["status"] == "not-tracking" and v["final_error_m"] > 0.4
    assert v["final_error_m"] > v["limits"]["final_error_m"]
    main(["simulate", "--plant", "manna", "--controller", "lqr", "--reference", "stairs",
          "--duration", "3s"])
    text = capsys.readouterr().out
    assert "verdict not-tracking: final error" in text


def test_the_standard_designs_still_track_the_stairs(capsys):
    """The designs the seeds run on the Inteco rig stay ok under the verdict."""
    for name in ("lqi", "lqr-tracking", "pid"):
        assert main(["simulate", "--controller", name, "--json"]) in (0, None)
        data = json.loads(capsys.readouterr().out)
        assert data["status"] == "ok", (name, data["verdict"])
