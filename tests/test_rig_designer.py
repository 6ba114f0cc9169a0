"""``rig.designer``: a run's online designs in a worker process of their own equal the same
designs made in process; a design's error reaches the caller by name; after the worker died
the run's designs are made in process."""

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.plants import get_plant
from maglab.rig.designer import DesignWorker, design_on_rig


def test_designs_in_the_worker_equal_those_made_here_and_survive_its_death():
    plant = get_plant("inteco-rig")
    worker = DesignWorker(plant, estimator="kf", position=None)
    try:
        for target, overrides in (("lqi", None), ("lqi", {"R": 0.5}), ("pid-antiwindup", None)):
            there = worker.design(target, overrides)
            here = design_on_rig(plant, target, estimator="kf", position=None,
                                 overrides=overrides)
            a, b = there.linear_form(), here.linear_form()
            for name in ("Ac", "Bc", "Cc", "Dc", "u0", "w0"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert worker._worker.jobs == 3  # made in the worker
        with pytest.raises(ParameterError, match="option 'kp' does not apply"):
            worker.design("lqi", {"kp": -160})
        with pytest.raises(ParameterError, match="not one of maglab's standard designs"):
            worker.design("designs/mine.toml", {"R": 0.5})
        worker._worker._proc.kill()  # the worker dies: the next design is made here
        worker._worker._proc.wait()
        again = worker.design("lqi", {"R": 2.0})
        assert worker._worker is None
        ref = design_on_rig(plant, "lqi", estimator="kf", position=None, overrides={"R": 2.0})
        np.testing.assert_array_equal(again.linear_form().Dc, ref.linear_form().Dc)
    finally:
        worker.close()
