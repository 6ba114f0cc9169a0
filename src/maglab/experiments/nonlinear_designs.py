"""The standard designs of the nonlinear and scheduled controllers (issue 19), by name, per
single-axis rig family: what ``maglab simulate/design/compare/zones --controller NAME`` run.

Common to every family: the planned trajectory's bandwidth ``w`` (the
:class:`~maglab.control.nonlinear.shaper.ReferenceShaper`; a 10 mm move then peaks at about
``0.26 w^2 D`` of acceleration, 1.6 m/s^2 on the AGH and Inteco rigs, well inside their force
ceilings and gravity), the error dynamics and, for ``gs-lqi`` and ``nmpc``, the rig's LQ
weights of :mod:`maglab.experiments.designs` (``Q``, ``R``, integral weight).

* ``flatness``: error poles ``flat_poles`` (integral, position, velocity, acceleration);
* ``backstepping``: gains ``c0..c3`` (closed-loop poles printed by ``maglab design``);
* ``smc``: surface poles ``surface_poles``, reaching rate ``eta`` [m/s^3], boundary layer
  ``phi`` [m/s^2] (inside it ``s`` decays with ``phi / eta``);
* ``super-twisting``: the same surface, ``k1 = 1.5 sqrt(L)``, ``k2 = 1.1 L`` (Levant) for a
  perturbation-rate bound ``L`` [m/s^4];
* ``gs-lqi``: nodes every ``node_step`` over the feasible travel (a margin from each end);
* ``nmpc``: ``N = 20`` at the rig's period, one RK4 step per sample, the QP solved by DAQP
  (``solver=`` one of :data:`~maglab.control.qp_solvers.QP_SOLVERS`).

The values were chosen on the nominal models for a settled, non-saturating response to a
start 5 mm off (AGH, Inteco) or 0.2 m off (Manna), with the rig's sensor chain and the EKF;
the MagnetoShield's on its staircase (``shield-stairs``, 13-15 mm) with its Hall sensor, 8-bit
D/A and the EKF (slower error poles than its open-loop pole end stuck to the coil).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglab.errors import ParameterError

__all__ = ["NONLINEAR_CONTROLLER_NAMES", "NonlinearRecipe", "design_nonlinear",
           "nonlinear_recipe_for"]

NONLINEAR_CONTROLLER_NAMES = ("flatness", "backstepping", "smc", "super-twisting", "gs-lqi",
                              "nmpc")


@dataclass(frozen=True)
class NonlinearRecipe:
    """Design defaults of the nonlinear controllers of one rig family (SI)."""

    family: str
    shaper_bandwidth: float
    flat_poles: tuple
    backstepping_c: tuple
    surface_poles: tuple
    eta: float
    phi: float
    twisting_L: float
    node_step: float
    node_margin: float
    nmpc_horizon: int = 20


_RECIPES = {
    "agh": NonlinearRecipe(
        family="agh", shaper_bandwidth=25.0, flat_poles=(-8.0, -25.0, -35.0, -45.0),
        backstepping_c=(8.0, 20.0, 25.0, 30.0), surface_poles=(-8.0, -25.0, -35.0),
        eta=300.0, phi=6.0, twisting_L=2000.0, node_step=2e-3, node_margin=1e-3),
    "inteco": NonlinearRecipe(
        family="inteco", shaper_bandwidth=25.0, flat_poles=(-8.0, -25.0, -35.0, -45.0),
        backstepping_c=(8.0, 20.0, 25.0, 30.0), surface_poles=(-8.0, -25.0, -35.0),
        eta=300.0, phi=6.0, twisting_L=2000.0, node_step=2e-3, node_margin=1e-3),
    "magnetoshield": NonlinearRecipe(
        # the magnet's open-loop pole sqrt(4 g / y) ~ 53 rad/s at 14 mm: error poles beyond it
        family="magnetoshield", shaper_bandwidth=25.0, flat_poles=(-20.0, -50.0, -70.0, -90.0),
        backstepping_c=(20.0, 50.0, 70.0, 90.0), surface_poles=(-20.0, -50.0, -70.0),
        eta=300.0, phi=6.0, twisting_L=5000.0, node_step=1e-3, node_margin=0.5e-3),
    "manna": NonlinearRecipe(
        family="manna", shaper_bandwidth=3.0, flat_poles=(-2.0, -6.0, -8.0, -10.0),
        backstepping_c=(2.0, 5.0, 6.0, 8.0), surface_poles=(-2.0, -6.0, -8.0),
        eta=20.0, phi=2.0, twisting_L=50.0, node_step=0.1, node_margin=0.05),
}


def nonlinear_recipe_for(plant) -> NonlinearRecipe:
    """The nonlinear design defaults of ``plant``'s family (single-axis rigs only)."""
    from maglab.experiments.designs import recipe_for

    family = recipe_for(plant).family
    if family not in _RECIPES:
        raise ParameterError(f"{plant.name}: the nonlinear controllers are for the single-axis "
                             f"rigs ({', '.join(_RECIPES)}), not {family}")
    if len(plant.states) != 3 or len(plant.inputs) != 1:
        raise ParameterError(f"{plant.name}: the nonlinear controllers need the single-coil "
                             f"configuration (3 states, 1 input)")
    return _RECIPES[family]


def _nodes(plant, rec: NonlinearRecipe) -> np.ndarray:
    lo, hi = plant.position_bounds
    a, b = lo + rec.node_margin, hi - rec.node_margin
    count = max(2, int(math.floor((b - a) / rec.node_step + 1e-9)) + 1)
    return np.linspace(a, b, count)


def design_nonlinear(name: str, plant, *, position: float | None = None,
                     Ts: float | None = None, solver: str | None = None):
    """The runtime controller ``name`` (one of :data:`NONLINEAR_CONTROLLER_NAMES`) for
    ``plant``, with its family's defaults; ``position`` is the design point of ``nmpc``'s
    terminal weight (the others are designed over the whole travel), ``solver`` its QP solver
    (default DAQP; the other controllers solve no QP and refuse it)."""
    from maglab.control import nonlinear as nl
    from maglab.experiments.designs import recipe_for

    if name not in NONLINEAR_CONTROLLER_NAMES:
        raise ParameterError(f"unknown nonlinear controller {name!r}; allowed: "
                             f"{', '.join(NONLINEAR_CONTROLLER_NAMES)}")
    if solver is not None and name != "nmpc":
        raise ParameterError(f"{name}: solves no QP; the solver option is for nmpc only")
    rec = nonlinear_recipe_for(plant)
    lin = recipe_for(plant)
    Ts = lin.Ts if Ts is None else float(Ts)
    position = lin.position if position is None else float(position)
    kw = {"Ts": Ts, "shaper_bandwidth": rec.shaper_bandwidth}
    if name == "flatness":
        return nl.flatness(plant, poles=rec.flat_poles, **kw)
    if name == "backstepping":
        return nl.backstepping(plant, c=rec.backstepping_c, **kw)
    if name == "smc":
        return nl.sliding_mode(plant, surface_poles=rec.surface_poles, eta=rec.eta,
                               phi=rec.phi, **kw)
    if name == "super-twisting":
        L = rec.twisting_L
        return nl.super_twisting(plant, surface_poles=rec.surface_poles, k1=1.5 * math.sqrt(L),
                                 k2=1.1 * L, **kw)
    if name == "gs-lqi":
        return nl.gain_scheduled_lqi(plant, nodes=_nodes(plant, rec), Q=lin.Q, R=lin.R,
                                     integral_weight=lin.integral_weight, **kw)
    from maglab.control.qp_solvers import DEFAULT_SOLVER

    return nl.nmpc(plant, horizon=rec.nmpc_horizon, Q=lin.Q, R=lin.R,
                   integral_weight=lin.integral_weight, position=position,
                   solver=DEFAULT_SOLVER if solver is None else solver, **kw)


def _pairs(values) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(values)]


def nonlinear_design_result(name: str, plant, *, position: float | None = None,
                            Ts: float | None = None, save: str | None = None,
                            solver: str | None = None) -> dict:
    """``maglab design NAME`` for a nonlinear controller: the JSON-ready description (the
    keys of the linear designs' result where they apply; ``closed_loop_poles`` are the
    design's error-dynamics poles in the s-plane, or for ``gs-lqi`` the largest frozen-point
    spectral radius in ``design``), optionally saved with :func:`save_nonlinear_design`."""
    ctrl = design_nonlinear(name, plant, position=position, Ts=Ts, solver=solver)
    poles = getattr(ctrl, "poles", None)
    result = {
        "method": name, "plant": plant.name, "domain": "nonlinear", "Ts": ctrl.Ts,
        "needs": ctrl.needs, "closed_loop_poles": _pairs(poles) if poles is not None else [],
        "u_min": ctrl.u_min.tolist(), "u_max": ctrl.u_max.tolist(), "K": None, "L": None,
        "margins": None, "design": ctrl.describe(),
    }
    if save:
        result["saved"] = save_nonlinear_design(ctrl, save, position=position)
    return result


def save_nonlinear_design(ctrl, path, *, position: float | None = None) -> str:
    """Write a standard nonlinear design to TOML (``method``, ``plant`` preset, ``Ts``,
    ``position``, ``nmpc``'s ``solver``): the file names the design,
    :func:`load_nonlinear_design` rebuilds it with the same defaults. Atomic (temporary
    name, then rename)."""
    from pathlib import Path

    from maglab.outputs import write_text

    lines = [f'method = "{ctrl.method}"', f'plant = "{ctrl.plant.name}"', f"Ts = {ctrl.Ts!r}"]
    if position is not None:
        lines.append(f"position = {float(position)!r}")
    if getattr(ctrl, "solver", None) is not None:
        lines.append(f'solver = "{ctrl.solver}"')
    write_text(Path(path), "\n".join(lines) + "\n")
    return str(path)


def is_nonlinear_design_file(path) -> bool:
    """Whether ``path`` is a file of :func:`save_nonlinear_design` (a ``method`` among
    :data:`NONLINEAR_CONTROLLER_NAMES`, no linear ``class``)."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except (OSError, ValueError):
        return False
    return data.get("method") in NONLINEAR_CONTROLLER_NAMES and "class" not in data


def load_nonlinear_design(path):
    """The controller saved by :func:`save_nonlinear_design` (the plant rebuilt from its
    preset)."""
    import tomllib

    from maglab.plants import get_plant

    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    try:
        method, preset, Ts = data["method"], data["plant"], float(data["Ts"])
    except (KeyError, TypeError, ValueError) as err:
        raise ParameterError(f"{path}: a nonlinear design needs method, plant and Ts "
                             f"({err})") from None
    return design_nonlinear(method, get_plant(preset), position=data.get("position"), Ts=Ts,
                            solver=data.get("solver"))
