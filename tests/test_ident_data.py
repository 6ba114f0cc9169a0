"""maglab.ident.data: the checked ExperimentData type and the loaders of the rig's files.

Recorded from the shared data: the identification files are sampled at 5 ms, not the 1 ms the
data README states for everything; the closed-loop logs are at 1 ms.
"""


import numpy as np
import pytest
from scipy.io import savemat

from maglab.errors import DataFormatError
from maglab.ident import (
    ExperimentData,
    SensorCalibration,
    load_csv,
    load_directory,
    load_experiment,
    load_logouts,
    load_mat,
    load_measurements,
    load_sensor_calibration,
    save_csv,
)
from shared_paths import DATA, needs_data


@needs_data
def test_real_measurements_file():
    rec = load_measurements(DATA / "identification" / "inductance" / "1.18.mat")
    assert rec.kind == "measurements"
    assert rec.names == ("z", "v", "I1", "I2", "U1", "U2")
    assert rec.units["z"] == "m" and rec.units["I1"] == "A" and rec.units["U1"] == "1"
    assert rec.n_samples == 4201
    assert rec.Ts == pytest.approx(5e-3)  # the README says 1 ms; these files are at 5 ms
    assert rec.as_array(["z", "I1"]).shape == (4201, 2)


@needs_data
def test_real_logouts_and_sensor_files():
    log = load_logouts(DATA / "closed-loop" / "step" / "lqi-kf.mat")
    assert log.kind == "logouts" and log.Ts == pytest.approx(1e-3)
    assert log.names[:3] == ("r", "z", "v") and "I1_hat" in log and log.n_samples == 15001
    cal = load_sensor_calibration(DATA / "identification" / "sensor" / "sensor_data.mat")
    assert isinstance(cal, SensorCalibration) and cal.distance.size == 36
    assert cal.distance[-1] == pytest.approx(0.0245)
    recs = load_directory(DATA / "identification" / "force")
    assert len(recs) == 19 and all(r.kind == "measurements" for r in recs)


@needs_data
def test_wrong_kind_of_file_is_named():
    with pytest.raises(DataFormatError, match="expected 'measurements', found a closed-loop"):
        load_measurements(DATA / "closed-loop" / "step" / "lqi-kf.mat")
    with pytest.raises(DataFormatError, match="sensor calibration"):
        load_logouts(DATA / "identification" / "sensor" / "sensor_data.mat")


def test_measurements_and_mls2em_struct(tmp_path):
    n = 50
    t = np.arange(n) * 1e-3
    m = np.vstack([t, 0.01 + 0 * t, 0 * t, 0.9 + 0 * t, 0.02 + 0 * t, 0.4 + 0 * t, 0 * t])
    savemat(tmp_path / "m.mat", {"measurements": m})
    rec = load_mat(tmp_path / "m.mat")
    assert rec.kind == "measurements" and rec["I1"][0] == pytest.approx(0.9)
    # the Inteco toolbox's "structure with time"
    sig = np.zeros((1, 4), dtype=[("values", object)])
    sig[0, 0]["values"] = (0.01 + 0 * t)[:, None]
    sig[0, 1]["values"] = (0 * t)[:, None]
    sig[0, 2]["values"] = np.column_stack([0.9 + 0 * t, 0.02 + 0 * t])
    sig[0, 3]["values"] = np.column_stack([0.4 + 0 * t, 0 * t])
    st = np.zeros((1, 1), dtype=[("time", object), ("signals", object)])
    st[0, 0]["time"] = t[:, None]
    st[0, 0]["signals"] = sig
    savemat(tmp_path / "s.mat", {"MLS2EMExpData": st})
    rec2 = load_measurements(tmp_path / "s.mat")
    assert rec2.kind == "MLS2EMExpData"
    assert set(rec2.names) == {"z", "v", "I1", "I2", "U1", "U2"}
    assert np.allclose(rec2["I2"], 0.02) and np.allclose(rec2["U1"], 0.4)


def test_csv_round_trip_with_units(tmp_path):
    rec = ExperimentData(time=np.arange(5) * 0.01, signals={"z": np.linspace(0.01, 0.012, 5),
                                                            "I1": np.ones(5)},
                         units={"z": "m", "I1": "A"})
    path = save_csv(rec, tmp_path / "r.csv")
    back = load_csv(path)
    assert back.names == ("z", "I1") and np.allclose(back["z"], rec["z"])
    (tmp_path / "mm.csv").write_text("t [ms],z [mm],I1 [mA],custom\n0,10,900,1\n5,11,950,2\n")
    with pytest.raises(DataFormatError, match="field 'custom': unit unknown"):
        load_csv(tmp_path / "mm.csv")
    mm = load_csv(tmp_path / "mm.csv", units={"custom": "1"})
    assert mm.time[1] == pytest.approx(5e-3) and mm["z"][0] == pytest.approx(0.010)
    assert mm["I1"][1] == pytest.approx(0.95) and load_experiment(path).kind == "csv"


@pytest.mark.parametrize(
    "time, signals, units, fragment",
    [
        ([0.0, 1.0, 1.0], {"z": [1.0, 2.0, 3.0]}, {}, "field 'time': expected strictly increasing"),
        ([0.0, 1.0, 2.0], {"z": [1.0, np.nan, 3.0]}, {}, "field 'z': expected finite values"),
        ([0.0, 1.0, 2.0], {"z": [1.0, 2.0]}, {}, "field 'z': expected 3 samples"),
        ([0.0, 1.0, 2.0], {"q": [1.0, 2.0, 3.0]}, {}, "field 'q': unit unknown"),
        ([0.0, 1.0, 2.0], {"z": [1.0, 2.0, 3.0]}, {"z": "furlong"}, "unit 'furlong'"),
        ([0.0], {"z": [1.0]}, {}, "at least 2 samples"),
    ],
)
def test_experiment_data_checks(time, signals, units, fragment):
    with pytest.raises(DataFormatError, match=fragment) as err:
        ExperimentData(time=np.array(time), signals={k: np.array(v) for k, v in signals.items()},
                       units=units, source="rig.mat")
    assert str(err.value).startswith("rig.mat:")


def test_bad_files(tmp_path):
    savemat(tmp_path / "x.mat", {"other": np.zeros(3)})
    with pytest.raises(DataFormatError, match=r"x.mat: expected a variable 'measurements'"):
        load_mat(tmp_path / "x.mat")
    savemat(tmp_path / "w.mat", {"measurements": np.zeros((5, 10))})
    with pytest.raises(DataFormatError, match=r"field 'measurements': expected a 7 x N array"):
        load_mat(tmp_path / "w.mat")
    (tmp_path / "junk.mat").write_text("not a mat file")
    with pytest.raises(DataFormatError, match="not a readable MATLAB"):
        load_mat(tmp_path / "junk.mat")
    with pytest.raises(DataFormatError, match="no such file"):
        load_mat(tmp_path / "missing.mat")
    (tmp_path / "b.csv").write_text("time,z\n0,0.01\n1,abc\n")
    with pytest.raises(DataFormatError, match=r"line 3, field 'z': expected a number"):
        load_csv(tmp_path / "b.csv")


def test_data_is_read_only_and_sliceable():
    rec = ExperimentData(time=np.arange(10.0), signals={"z": np.arange(10.0)}, units={})
    with pytest.raises(ValueError):
        rec["z"][0] = 5.0
    part = rec.slice(2, 5)
    assert part.n_samples == 3 and part.time[0] == 2.0
    with pytest.raises(DataFormatError, match="expected signal"):
        rec.require("I1")
