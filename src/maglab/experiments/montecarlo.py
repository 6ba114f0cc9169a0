"""Monte Carlo over a preset's parameters and the initial position: many runs of one scenario.

Each run draws relative parameter deviations (one standard deviation per named parameter,
Gaussian) and an initial position offset (uniform), then the whole batch runs in
:func:`maglab.sim.simulate_batch` (compiled, on every core). The summary gives the fraction
that kept levitation and the spread of the tracking metrics.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maglab.errors import ParameterError
from maglab.experiments.designs import recipe_for
from maglab.experiments.runner import Scenario, build_loop, build_plant
from maglab.linear import equilibrium
from maglab.outputs import atomic_output
from maglab.sim import reference_by_name, simulate_batch
from maglab.sim.engine import _compiled_ready, compiled_plan
from maglab.sim.references import load_reference
from maglab.sim.setpoints import setpoint_warnings
from maglab.sim.verdict import DEFAULT_LIMITS, VerdictLimits

__all__ = ["MonteCarloResult", "monte_carlo", "parse_spread", "write_results",
           "RESULT_SUFFIXES"]

#: The formats of ``maglab batch --results``.
RESULT_SUFFIXES = (".csv", ".parquet")


def parse_spread(text: str | None) -> dict[str, float]:
    """``"m=1%,k=2%"`` -> ``{"m": 0.01, "k": 0.02}`` (relative standard deviations)."""
    out: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in (text or "").split(","))):
        name, sep, value = item.partition("=")
        value = value.strip()
        scale = 0.01 if value.endswith("%") else 1.0
        try:
            rel = float(value.rstrip("%")) * scale
        except ValueError:
            rel = float("nan")
        if not sep or not name.strip() or not (np.isfinite(rel) and rel >= 0):
            raise ParameterError(
                f"--spread: {item!r} must read NAME=VALUE% (a relative standard deviation >= 0), "
                "e.g. m=1%,k=2%"
            )
        if name.strip() in out:
            raise ParameterError(f"--spread: {name.strip()!r} is given twice")
        out[name.strip()] = rel
    return out


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """A batch and what was drawn: ``params`` (N parameter objects), ``x0 (N, n)``, the names
    of the spread parameters (``spread``)."""

    batch: object
    params: tuple
    x0: np.ndarray
    spread: tuple[str, ...] = ()
    position_index: int = 0
    warnings: tuple[str, ...] = ()

    def summary(self) -> dict:
        """Every status counted (``status_counts``, :data:`maglab.sim.verdict.STATUSES`
        order), the share of ``ok`` runs (levitated and tracked), RMS error statistics [m] of
        the ``ok`` runs, simulated trajectory-seconds, the wall time of the compiled batch
        [s] and the set-point warnings (:func:`maglab.sim.setpoints.setpoint_warnings`)."""
        b = self.batch
        ok = np.array([s == "ok" for s in b.status])
        rms = np.asarray(b.results["rms_error"])[ok]
        counts = b.status_counts()
        stats = ({"mean": float(rms.mean()), "p5": float(np.percentile(rms, 5)),
                  "median": float(np.median(rms)), "p95": float(np.percentile(rms, 95)),
                  "max": float(rms.max())} if rms.size else {})
        return {"runs": b.size, "status_counts": counts, "ok_runs": int(ok.sum()),
                "success_fraction": float(ok.sum()) / b.size,
                "rms_error": stats, "trajectory_seconds": b.trajectory_seconds,
                "wall_time": b.wall_time, "warnings": list(self.warnings)}

    def rows(self) -> dict[str, np.ndarray]:
        """The per-run results as columns: ``run``, ``status``, the drawn parameters, the
        initial position ``x0_m`` and :data:`maglab.sim.batch.RESULT_COLUMNS`."""
        cols: dict[str, np.ndarray] = {"run": np.arange(self.batch.size),
                                       "status": np.array(self.batch.status, dtype=object)}
        for name in self.spread:
            cols[name] = np.array([getattr(p, name) for p in self.params])
        cols["x0_m"] = np.asarray(self.x0)[:, self.position_index]
        cols.update(self.batch.results)
        return cols

    def write_results(self, path) -> Path:
        """The per-run results (:meth:`rows`) to ``.csv`` or ``.parquet``, written to a
        temporary name and renamed (:mod:`maglab.outputs`)."""
        return write_results(self.rows(), path)


def write_results(cols: dict, path) -> Path:
    """Columns ``cols`` to ``path`` (``.csv`` or ``.parquet``, by its suffix), atomically."""
    import pyarrow as pa

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in RESULT_SUFFIXES:
        raise ParameterError(f"{path}: per-run results are written as "
                             f"{' or '.join(RESULT_SUFFIXES)}, not {path.suffix or '(none)'}")
    table = pa.table({k: (pa.array(list(v), pa.string()) if k == "status" else pa.array(v))
                      for k, v in cols.items()})
    with atomic_output(path) as tmp:
        if suffix == ".csv":
            import pyarrow.csv as pacsv

            pacsv.write_csv(table, tmp)
        else:
            import pyarrow.parquet as pq

            pq.write_table(table, tmp)
    return path


def monte_carlo(scenario: Scenario, *, runs: int, spread: dict[str, float],
                x0_spread: float = 0.0, substeps: int | None = None, traces: bool = False,
                limits: VerdictLimits = DEFAULT_LIMITS, progress=None) -> MonteCarloResult:
    """``runs`` runs of ``scenario`` with parameters ``p (1 + s z)`` (``z`` standard normal,
    ``s = spread[name]``) and initial positions ``x0 + U(-x0_spread, x0_spread)`` [m] at rest
    (``x0``: each run's equilibrium at the reference's start, or ``scenario.x0_position``
    with the current of the design point); the estimator starts at the nominal plant's
    equilibrium. Seeded by ``scenario.seed``. Only the per-run results are kept unless
    ``traces`` (:func:`maglab.sim.simulate_batch`); ``limits`` are the verdict's,
    ``progress`` is called with the runs each finished chunk holds."""
    if not (isinstance(runs, int) and runs >= 1):
        raise ParameterError(f"monte_carlo: runs must be an integer >= 1, got {runs!r}")
    if not (np.isfinite(x0_spread) and x0_spread >= 0):
        raise ParameterError(f"monte_carlo: x0 spread must be >= 0 m, got {x0_spread!r}")
    plant = build_plant(scenario)
    loop = build_loop(plant, scenario)
    if _compiled_ready(plant, loop) is None:
        _, why = compiled_plan(plant, loop)
        raise ParameterError(
            f"batch: {scenario.controller} with {scenario.estimator} on {plant.name} does not "
            f"run in the compiled loop ({why}); run such cases one at a time with `maglab "
            "simulate`"
        )
    fields = {f.name for f in dataclasses.fields(plant.params)}
    for name in spread:
        value = getattr(plant.params, name, None)
        if name not in fields or not isinstance(value, float):
            numeric = sorted(f for f in fields if isinstance(getattr(plant.params, f), float))
            raise ParameterError(f"--spread: {plant.name} has no parameter {name!r}; it has "
                                 f"{', '.join(numeric)}")
    ref = (load_reference(scenario.reference[5:]) if scenario.reference.startswith("file:")
           else reference_by_name(scenario.reference))
    rng = np.random.default_rng(scenario.seed)
    draws = rng.standard_normal((runs, len(spread)))
    params = []
    for i, row in enumerate(draws):
        values = {name: getattr(plant.params, name) * (1.0 + rel * z)
                  for (name, rel), z in zip(spread.items(), row, strict=True)}
        try:
            params.append(dataclasses.replace(plant.params, **values))
        except ParameterError as err:
            drawn = ", ".join(f"{k} = {v:.6g}" for k, v in values.items())
            raise ParameterError(f"--spread: run {i} drew {drawn}, which {plant.name} rejects "
                                 f"({err}); use a smaller spread") from None
    # at rest; without x0_position at each run's own equilibrium at the reference's start,
    # with it at that position with the current of the design point (as `maglab simulate`)
    design = recipe_for(plant).position if scenario.position is None else scenario.position
    start = float(ref(0.0)) if scenario.x0_position is None else design
    x0 = np.array([equilibrium(dataclasses.replace(plant, params=p), position=start).x
                   for p in params])
    ip = plant.position_index
    if scenario.x0_position is not None:
        x0[:, ip] = scenario.x0_position
    x0[:, ip] += rng.uniform(-x0_spread, x0_spread, runs)
    # the estimator starts where the nominal plant would rest: it does not know the draw
    est_x0 = equilibrium(plant, position=float(ref(0.0))).x
    batch = simulate_batch(plant, loop, ref, duration=scenario.duration, x0=x0, params=params,
                           rng=rng, substeps=substeps, estimator_x0=est_x0, traces=traces,
                           limits=limits, progress=progress)
    # set points the position sensor cannot see (maglab.sim.setpoints), as simulate says
    seen = tuple(setpoint_warnings(plant, batch.reference, sensors=loop.sensors))
    return MonteCarloResult(batch=batch, params=tuple(params), x0=x0, spread=tuple(spread),
                            position_index=ip, warnings=seen)
