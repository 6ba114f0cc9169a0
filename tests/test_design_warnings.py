"""``maglab design`` warns when the loop it designed is unstable or has small margins."""

import json
from types import SimpleNamespace

import numpy as np

from maglab.cli import main
from maglab.control.health import MARGIN_THRESHOLDS, design_warnings
from maglab.experiments.designs import design_controller, design_estimator
from maglab.plants import get_plant


def test_an_unstable_pole_placement_is_warned_on_stderr_and_in_json(capsys):
    code = main(["design", "place", "inteco-rig", "--poles=10,-40,-50", "--json"])
    out, err = capsys.readouterr()
    assert code in (0, None)
    warnings = json.loads(out)["warnings"]
    assert warnings[0].startswith("unstable closed loop: pole(s) 1.01")
    assert len(err.strip().splitlines()) == 1 and "unstable closed loop" in err


def test_the_standard_lqi_draws_no_warning_the_rig_pid_small_margins(capsys):
    assert main(["design", "lqi", "inteco-rig", "--json"]) in (0, None)
    out, err = capsys.readouterr()
    assert json.loads(out)["warnings"] == [] and err == ""
    # the rig's PID (seed 001): phase margin under 1 deg, 1/||S||inf 0.013
    pid = design_controller("pid", get_plant("inteco-rig"))
    (line,) = design_warnings(pid)
    assert line.startswith("small margins:") and "phase margin 0.75 deg" in line
    assert "stability margin 1/||S||inf 0.0129" in line
    assert MARGIN_THRESHOLDS == {"gain_margin_db": 6.0, "phase_margin_deg": 30.0,
                                 "stability_margin": 0.5}


def test_estimators_are_judged_on_their_error_poles():
    plant = get_plant("inteco-rig")
    kf = design_estimator("kf", plant)
    assert design_warnings(kf, estimator=True) == []
    # the estimator designs refuse unstable poles themselves; a saved one is still checked
    saved = SimpleNamespace(poles=np.array([0.5, 1.2]), model=SimpleNamespace(dt=1e-3))
    (line,) = design_warnings(saved, estimator=True)
    assert line == "unstable estimator: error pole(s) 1.2 on or outside the unit circle"


def test_design_at_a_point_the_sensor_cannot_see_is_warned(capsys):
    """Issue 13: the Inteco sensor saturates at 20 mm while the coil holds the ball to
    22.9 mm; a design at 21 mm says so (stderr and --json), one at 12 mm does not."""
    import json

    from maglab.cli.main import main

    assert main(["design", "lqi", "inteco-rig", "--at", "21mm", "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert any("position sensor's range [0, 20] mm" in w for w in out["warnings"])
    assert "maglab: warning:" in captured.err and "21 mm" in captured.err
    assert main(["design", "lqi", "inteco-rig", "--at", "12mm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert not any("sensor's range" in w for w in out["warnings"])


def test_analyze_and_batch_warn_of_a_point_the_sensor_cannot_see(capsys):
    """The same warning from ``analyze --at`` and ``batch`` (stderr and --json)."""
    import json

    from maglab.cli.main import main

    assert main(["analyze", "inteco-rig", "--at", "21mm", "--json"]) == 0
    captured = capsys.readouterr()
    assert any("position sensor's range [0, 20] mm" in w
               for w in json.loads(captured.out)["warnings"])
    assert "maglab: warning:" in captured.err
    assert main(["analyze", "inteco-rig", "--at", "12mm", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []
    assert main(["batch", "--runs", "2", "--reference", "21mm", "--duration", "0.2s",
                 "--json"]) == 0
    captured = capsys.readouterr()
    batch = json.loads(captured.out)
    assert any("z = 21 mm is above" in w for w in batch["warnings"])
    assert "maglab: warning:" in captured.err
