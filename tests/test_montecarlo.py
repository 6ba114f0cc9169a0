"""Monte Carlo batches (``maglab.experiments.montecarlo``, ``maglab batch``)."""

import json

import numpy as np
import pytest

from maglab.cli import main
from maglab.errors import ParameterError
from maglab.experiments.montecarlo import monte_carlo, parse_spread
from maglab.experiments.runner import Scenario


def test_parse_spread_reads_percentages_and_fractions():
    assert parse_spread("m=1%, k=0.02") == {"m": 0.01, "k": 0.02}
    assert parse_spread("") == {}
    for bad in ("m", "m=-1%", "=2%", "m=x"):
        with pytest.raises(ParameterError, match="--spread"):
            parse_spread(bad)


def test_monte_carlo_draws_what_it_says_and_is_seeded():
    sc = Scenario(controller="lqi", estimator="kf", reference="step", duration=0.5, seed=3)
    a = monte_carlo(sc, runs=6, spread={"m": 0.02}, x0_spread=5e-4)
    b = monte_carlo(sc, runs=6, spread={"m": 0.02}, x0_spread=5e-4)
    masses = np.array([p.m for p in a.params])
    assert np.unique(masses).size == 6 and np.all(np.abs(masses / 0.06054 - 1) < 0.1)
    assert np.all(np.abs(a.x0[:, 0] - 0.010) <= 5e-4) and np.unique(a.x0[:, 0]).size == 6
    np.testing.assert_array_equal(a.batch.positions, b.batch.positions)
    s = a.summary()
    assert s["runs"] == 6 and s["status_counts"] == {"ok": 6} and s["success_fraction"] == 1.0
    assert 0 < s["rms_error"]["median"] <= s["rms_error"]["max"] < 2e-3
    assert s["trajectory_seconds"] == pytest.approx(3.0)


def test_monte_carlo_counts_lost_runs():
    """Initial offsets of +-12 mm around 10 mm: some runs start on the floor side far enough
    that the LQR cannot catch the ball, and the summary says so."""
    sc = Scenario(controller="lqr-tracking", estimator="none", reference="step", duration=0.5,
                  noise=False, seed=1)
    s = monte_carlo(sc, runs=16, spread={}, x0_spread=0.012).summary()
    assert 0 < s["success_fraction"] < 1
    assert sum(s["status_counts"].values()) == 16 and s["status_counts"].get("ok", 0) < 16


def test_batch_command_json_and_errors(capsys):
    code = main(["batch", "--runs", "4", "--duration", "0.5s", "--spread", "m=1%,k=2%",
                 "--x0-spread", "0.2mm", "--json"])
    assert code in (0, None)
    payload = json.loads(capsys.readouterr().out)
    assert payload["runs"] == 4 and payload["success_fraction"] == 1.0
    assert set(payload) >= {"plant", "controller", "status_counts", "rms_error",
                            "trajectory_seconds", "wall_time"}
    assert main(["batch", "--runs", "4", "--spread", "q=1%"]) == 2
    err = capsys.readouterr().err
    assert "no parameter 'q'" in err and len(err.strip().splitlines()) == 1


def test_monte_carlo_explains_what_it_cannot_run():
    with pytest.raises(ParameterError, match="given twice"):
        parse_spread("m=1%,m=2%")
    sc = Scenario(controller="lqi", estimator="kf", reference="step", duration=0.2, seed=0)
    with pytest.raises(ParameterError, match="smaller spread"):
        monte_carlo(sc, runs=50, spread={"m": 1.5})
    with pytest.raises(ParameterError, match="maglab simulate"):
        monte_carlo(Scenario(controller="mpc", estimator="kf", reference="step", duration=0.2),
                    runs=2, spread={})


def test_monte_carlo_x0_position_uses_the_design_current():
    sc = Scenario(controller="lqi", estimator="kf", reference="step", duration=0.2,
                  x0_position=0.011, seed=0)
    r = monte_carlo(sc, runs=3, spread={"k": 0.02})
    assert np.all(r.x0[:, 0] == 0.011) and np.all(r.x0[:, 1] == 0.0)
    from maglab.linear import equilibrium
    from maglab.plants import get_plant

    base = equilibrium(get_plant("inteco-rig"), position=0.010).x[2]
    assert np.all(np.abs(r.x0[:, 2] - base) < 0.05 * base)
