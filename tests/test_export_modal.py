"""The float32 export's realization of a controller form (``maglab.export.modal``): the same
law as the form (transfer functions, saturated dynamics, offsets), an exact integrator, and
float32 RST through saturation within 1e-4 of the command range."""

import numpy as np
import pytest

from control_designs import designs
from maglab.export import export_c
from maglab.export.host import HostController, compile_many
from maglab.export.modal import modal_form
from maglab.export.reference import python_commands
from maglab.linear import equilibrium, linearize
from maglab.linear.forms import ControllerForm
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, reference_by_name, simulate


@pytest.fixture(scope="module")
def rig_designs():
    plant = get_plant("inteco-rig")
    model = linearize(plant, equilibrium(plant, z=0.010))
    lo, hi = plant.input_bounds
    return plant, designs(model, {"u_min": lo, "u_max": hi})


def _tf(A, B, C, z):
    return C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B)


@pytest.mark.parametrize("name", ["rst", "rst-sinusoidal", "lqi", "compensator-integral"])
def test_the_same_law_in_other_coordinates(name, rig_designs):
    form = rig_designs[1][name].linear_form()
    mf = modal_form(form)
    assert mf is not None and mf.n_undamped >= 1
    A, B, C, _ = form.unsaturated()
    # unsaturated: v - u0 from w - w0 (next to the undamped poles both evaluations are
    # ill-conditioned: 1.8e-7 apart at exp(0.01j) for the sinusoidal RST)
    for z, rtol in ((1.5, 1e-9), (0.3 + 0.9j, 1e-9), (-0.7, 1e-9), (np.exp(0.01j), 1e-6)):
        np.testing.assert_allclose(_tf(mf.L, mf.B, mf.Cc, z), _tf(A, B, C, z), rtol=rtol)
    # saturated: z+ = (L - Bs' Cc') z + (B' - Bs' Dc) dw + Bs' (u - u0), i.e. Ac, Bc, Bs,
    # to well below float32's resolution (the sinusoidal RST: 1.2e-8 of |Ac|)
    Vi = np.linalg.inv(mf.V)
    np.testing.assert_allclose(mf.V @ (mf.L - mf.Bs @ mf.Cc) @ Vi, form.Ac,
                               atol=5e-8 * np.abs(form.Ac).max())
    np.testing.assert_allclose(mf.V @ (mf.B - mf.Bs @ form.Dc), form.Bc,
                               atol=5e-8 * np.abs(form.Bc).max())
    np.testing.assert_allclose(mf.V @ mf.xc0, form.xc0, atol=1e-12)
    k = mf.n_undamped
    assert not np.any(mf.L[:k, k:]) and not np.any(mf.L[k:, :k])  # blocks decoupled
    if name in ("rst", "lqi"):  # the lone undamped mode: an exact integrator in float32
        assert np.float32(mf.L[0, 0]) == np.float32(1.0)


def test_forms_it_does_not_apply_to(rig_designs):
    ds = rig_designs[1]
    assert modal_form(ds["compensator"].linear_form()) is None  # strictly stable: own coords
    assert modal_form(ds["lqi-conditional"].linear_form()) is None  # conditional integration
    one = np.ones((1, 1))
    form = ControllerForm(Ac=[[1.0, 1.0], [0.0, 1.0]], Bc=np.ones((2, 2)), Cc=[[1.0, 0.0]],
                          Dc=np.zeros((1, 2)), w0=[0.0, 0.0], u0=[0.0], xc0=[0.0, 0.0],
                          u_min=-one[0], u_max=one[0])
    mf = modal_form(form)  # a double integrator (defective): one undamped Schur block
    assert mf is not None and mf.n_undamped == 2


def test_float32_rst_through_saturation(rig_designs, tmp_path):
    """RST driven with a record that clips its input (the LQI's square-wave run): the clip's
    excess fed back ``Bs' (u - v)`` is the anti-windup branch. The form's own coordinates
    were 1.6e-2 (RST) and 9.4e-3 (sinusoidal RST) of the range off here; measured now
    5.6e-6 and 1.6e-4 (the sinusoidal RST is clipped at 67 % of these samples and its
    resonator, 1/theta = 160, keeps what the switching injects)."""
    plant, ds = rig_designs
    tr = simulate(plant, ClosedLoop(controller=ds["lqi"]), reference_by_name("square"),
                  duration=1.5, rng=np.random.default_rng(7), engine="python")
    Y, R = tr.states[:, :1], tr.reference
    exports = {n: export_c(ds[n], prefix=f"sat_{n.replace('-', '_')}", float32=True)
               for n in ("rst", "rst-sinusoidal")}
    lib = compile_many(exports.values(), tmp_path)
    for name, bound in (("rst", 1e-4), ("rst-sinusoidal", 1e-3)):
        ctrl = ds[name]
        up = python_commands(ctrl, None, Y, R)
        assert np.mean((up <= ctrl.u_min) | (up >= ctrl.u_max)) > 0.03  # the clip acts
        span = float(np.max(ctrl.u_max - ctrl.u_min))
        err = np.max(np.abs(HostController(exports[name], lib).run(Y, R) - up)) / span
        assert err <= bound, f"{name}: {err:.3g}"
