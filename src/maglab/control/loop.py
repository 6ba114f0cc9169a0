"""Closing a controller's linear realization with a plant model: closed-loop poles, the closed
loop from the reference, the loop transfer function at the plant input and its margins.

The plant model is taken in the controller's time domain: a controller with a period ``Ts``
is closed with the ZOH discretization of a continuous model at ``Ts`` (exactly what the
sampled-data loop does at the sampling instants); a controller without a period (a
continuous design without ``Ts``) with the continuous model.

:func:`loop_transfer` and :func:`stability_margins` use python-control (imported when called:
it loads matplotlib); the rest, and every design function, needs only numpy and scipy.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from maglab.errors import DesignError, ParameterError
from maglab.linear import LinearModel

__all__ = ["closed_loop", "closed_loop_poles", "loop_transfer", "stability_margins"]


def _plant_for(controller, model: LinearModel | None) -> LinearModel:
    model = controller.model if model is None else model
    Ts = controller.Ts
    if Ts is None:
        if model.is_discrete:
            raise ParameterError(
                "closed_loop: the controller is continuous (no Ts) but the model is discrete"
            )
        return model
    if model.is_discrete:
        if not np.isclose(model.dt, Ts, rtol=1e-9, atol=0.0):
            raise ParameterError(
                f"closed_loop: the model's dt = {model.dt:g} s differs from the controller's "
                f"Ts = {Ts:g} s"
            )
        return model
    return model.discretize(Ts, method="zoh")


def _pieces(controller, model):
    plant = _plant_for(controller, model)
    real = controller.realization()
    n = plant.n_states
    if controller.needs == "state":
        Cm, Dm = np.eye(n), np.zeros((n, plant.n_inputs))
    else:
        Cm, Dm = plant.C, plant.D
    q = Cm.shape[0]
    if real.n_inputs != q + 1:
        raise ParameterError(
            f"closed_loop: the controller takes {real.n_inputs - 1} measurements, the model "
            f"gives {q}"
        )
    if np.any(Dm) and np.any(real.D[:, :q]):
        raise DesignError("closed_loop: a plant with D != 0 and a controller with direct "
                          "feedthrough form an algebraic loop")
    return plant, real, Cm, Dm, q


def closed_loop(controller, model: LinearModel | None = None) -> LinearModel:
    """The linear closed loop from the reference deviation ``r - r_op``.

    States ``[plant states, controller states]``; outputs the plant outputs then the plant
    inputs (``u - u_op``). Saturation is ignored. ``model`` defaults to the design model.
    """
    plant, real, Cm, Dm, q = _pieces(controller, model)
    Ap, Bp, Cp, Dp = plant.A, plant.B, plant.C, plant.D
    Ac, Bc, Cc, Dc = real.A, real.B, real.C, real.D
    Bcm, Bcr = Bc[:, :q], Bc[:, q:]
    Dcm, Dcr = Dc[:, :q], Dc[:, q:]
    # u = Cc xc + Dcm (Cm xp + Dm u) + Dcr r; Dm Dcm = 0 (checked), so u is explicit
    Ku = np.eye(plant.n_inputs) - Dcm @ Dm
    Kui = np.linalg.inv(Ku)
    Ux = Kui @ Dcm @ Cm          # u = Ux xp + Uc xc + Ur r
    Uc = Kui @ Cc
    Ur = Kui @ Dcr
    A = np.block([[Ap + Bp @ Ux, Bp @ Uc], [Bcm @ (Cm + Dm @ Ux), Ac + Bcm @ Dm @ Uc]])
    B = np.vstack([Bp @ Ur, Bcr + Bcm @ Dm @ Ur])
    C = np.vstack([np.hstack([Cp + Dp @ Ux, Dp @ Uc]), np.hstack([Ux, Uc])])
    D = np.vstack([Dp @ Ur, Ur])
    return LinearModel(
        A=A, B=B, C=C, D=D, dt=plant.dt,
        state_names=tuple(plant.state_names) + tuple(real.state_names),
        input_names=("r",),
        output_names=tuple(plant.output_names) + tuple(plant.input_names),
    )


def closed_loop_poles(controller, model: LinearModel | None = None) -> np.ndarray:
    """Poles of :func:`closed_loop` (z-plane when the controller has a period)."""
    return closed_loop(controller, model).poles()


def loop_transfer(controller, model: LinearModel | None = None):
    """The loop transfer function ``L = -C(s) P(s)`` broken at the (single) plant input, as a
    :class:`control.StateSpace`; the closed loop is stable iff ``1 + L`` has no zeros outside
    the stability region (Nyquist)."""
    import control

    plant, real, Cm, Dm, q = _pieces(controller, model)
    if plant.n_inputs != 1:
        raise ParameterError(
            f"loop_transfer: needs a single-input plant, this one has {plant.n_inputs} inputs"
        )
    n, nc = plant.n_states, real.n_states
    Bcm, Dcm = real.B[:, :q], real.D[:, :q]
    A = np.block([[plant.A, np.zeros((n, nc))], [Bcm @ Cm, real.A]])
    B = np.vstack([plant.B, Bcm @ Dm])
    C = -np.hstack([Dcm @ Cm, real.C])
    D = -Dcm @ Dm
    return control.ss(A, B, C, D, dt=0 if plant.dt is None else plant.dt)


def stability_margins(controller, model: LinearModel | None = None) -> dict | None:
    """Gain and phase margins of the SISO loop (``None`` for several inputs).

    Keys: ``gain_margin`` (factor; below 1 it is the gain *reduction* margin an open-loop
    unstable plant has), ``gain_margin_db``, ``phase_margin_deg``, ``phase_crossover`` and
    ``gain_crossover`` [rad/s], ``stability_margin`` (least distance of the Nyquist curve to
    -1). Values python-control cannot find are ``inf``/``nan``.
    """
    import control

    if controller.model.n_inputs != 1:
        return None
    try:
        L = loop_transfer(controller, model)
    except (ParameterError, DesignError):
        return None
    with np.errstate(all="ignore"), warnings.catch_warnings():
        # python-control falls back to its frequency-response method for some discrete
        # loops and scipy warns about badly scaled polynomials on the way: both are expected
        warnings.simplefilter("ignore")
        gm, pm, sm, wpc, wgc, _ = control.stability_margins(L)
    gm, pm, sm, wpc, wgc = (float(v) for v in (gm, pm, sm, wpc, wgc))
    return {
        "gain_margin": gm,
        "gain_margin_db": 20.0 * math.log10(gm) if gm > 0 and math.isfinite(gm) else math.nan,
        "phase_margin_deg": pm,
        "phase_crossover": wpc,
        "gain_crossover": wgc,
        "stability_margin": sm,
    }
