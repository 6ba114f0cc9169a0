"""Safety supervision of a rig run (always on): one :class:`Supervisor` checks every sample.

Rules (each trip names its reason; the loop then commands the safe value at once):

* ``envelope``: the measured position outside ``[z_min, z_max]`` for ``persist`` samples;
* ``current-limit``: a measured coil current above ``i_max``;
* ``coil-heating``: the I^2 t budget spent: ``H[k+1] = max(0, H[k] + Ts (I^2 - I_rated^2))``
  above ``i2t_limit`` [A^2 s] (seed 000 section 2.3: the coil heats when the ball is far
  from the equilibrium and the current stays near its maximum);
* ``command-limit``: a non-finite command, or one outside the rig's command range;
* ``sensor-non-finite``, ``sensor-out-of-range`` (outside the signal table's range),
  ``sensor-stuck`` (the position reading bit-identical for ``stuck_samples`` while the
  command moved by more than ``stuck_command`` of its range: the loop acts and the reading
  does not answer; a settled loop whose sensor is quiet below its converter's step reads
  the same value with the command at rest, and is not a fault). Judged once the reading
  has moved since the start: before that the ball rests on its support or in the hand,
  which an ideal sensor (as only a model has: ``virtual:manna``) reads as one value while
  the command rises;
* ``sequence-gap``: rig frames lost (the rig's sequence numbers jump by more than the late
  answers seen meanwhile): a score that gains 1 per lost frame and loses 1 % per sample,
  above ``gap_score``;
* ``rig-watchdog``: the rig reports that its watchdog fired;
* ``host-watchdog``: no measurement for ``host_watchdog`` periods (run status ``rig-lost``);
* ``overrun``: ``max_misses`` consecutive missed deadlines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from maglab.errors import ParameterError
from maglab.rig import protocol as P

__all__ = ["SafetyLimits", "Supervisor", "TRIP_REASONS", "limits_for"]

TRIP_REASONS = ("envelope", "current-limit", "coil-heating", "command-limit",
                "sensor-non-finite", "sensor-out-of-range", "sensor-stuck", "sequence-gap",
                "rig-watchdog", "host-watchdog", "overrun")


@dataclass(frozen=True)
class SafetyLimits:
    """Limits of a run (SI). ``position_index``/``current_index`` are indices into the
    measurement vector (``None``: no such signal)."""

    z_min: float
    z_max: float
    i_max: float
    i_rated: float
    i2t_limit: float
    position_index: int = 0
    current_index: int | None = 1
    persist: int = 5
    stuck_samples: int = 50
    stuck_command: float = 1e-4
    gap_score: float = 5.0
    host_watchdog: int = 20
    max_misses: int = 10

    def __post_init__(self) -> None:
        if not self.z_min < self.z_max:
            raise ParameterError(f"safety: envelope z_min = {self.z_min} must be < z_max = "
                                 f"{self.z_max}")
        for name in ("persist", "stuck_samples", "host_watchdog", "max_misses"):
            if getattr(self, name) < 1:
                raise ParameterError(f"safety: {name} must be >= 1")
        if not self.stuck_command >= 0:
            raise ParameterError(f"safety: stuck_command must be >= 0 (a share of the "
                                 f"command's range), got {self.stuck_command}")

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


def limits_for(plant, info, **overrides) -> SafetyLimits:
    """Default limits from the plant and the rig's signal table: the envelope is the position
    sensor's range less 0.2 mm at each end; the current limit the coil's steady maximum
    (``plant.current_limits``) plus 10 %; the rated current 60 % of it and an I^2 t budget of
    2 s at the maximum."""
    meas = info.measurements
    names = [s.name for s in meas]
    pos_name = plant.states[plant.position_index].name
    if pos_name not in names:
        raise ParameterError(f"safety: the rig measures {', '.join(names)}, not the position "
                             f"{pos_name!r}")
    ip = names.index(pos_name)
    z_lo, z_hi = meas[ip].low, meas[ip].high
    p_lo, p_hi = plant.position_bounds
    z_lo = p_lo if not math.isfinite(z_lo) else z_lo
    z_hi = p_hi if not math.isfinite(z_hi) else z_hi
    current = plant.states[plant.current_index].name if hasattr(plant, "current_index") else None
    ic = names.index(current) if current in names else None
    i_top = float(plant.current_limits[1]) if hasattr(plant, "current_limits") else math.inf
    i_max = 1.1 * i_top
    i_rated = 0.6 * i_top
    i2t = 2.0 * (i_top**2 - i_rated**2) if math.isfinite(i_top) else math.inf
    values = dict(z_min=z_lo + 2e-4, z_max=z_hi - 2e-4, i_max=i_max, i_rated=i_rated,
                  i2t_limit=i2t, position_index=ip, current_index=ic)
    values.update({k: v for k, v in overrides.items() if v is not None})
    return SafetyLimits(**values)


class Supervisor:
    """Per-sample checks; ``check_*`` return a trip reason or ``None``."""

    def __init__(self, limits: SafetyLimits, info, Ts: float) -> None:
        self.lim = limits
        self.Ts = Ts
        meas = info.measurements
        self.y_lo = [s.low for s in meas]
        self.y_hi = [s.high for s in meas]
        self.u_lo = [s.low for s in info.commands]
        self.u_hi = [s.high for s in info.commands]
        # the command range as the rig checks it: bounds and commands travel as float32
        # (docs/rig-protocol.md), so a command at a bound of the design's (float64) clip may
        # exceed the table's float32 bound by up to one float32 step and still arrive at it
        self.u_lo_checked = [lo - _float32_slack(lo) for lo in self.u_lo]
        self.u_hi_checked = [hi + _float32_slack(hi) for hi in self.u_hi]
        self.heat = 0.0
        self.heat_max = 0.0
        self.gap = 0.0
        self.outside = 0
        self.same = 0
        self.last_z = math.nan
        self.stuck_watch = False  # the position reading has moved since the first
        spans = [hi - lo for lo, hi in zip(self.u_lo, self.u_hi, strict=True)]
        # the command's move that counts while the reading stands still: stuck_command of
        # its range, at least two of its steps (the rig's resolution)
        self.u_move = [max(limits.stuck_command * (w if math.isfinite(w) else 1.0),
                           2 * c.resolution) for w, c in zip(spans, info.commands, strict=True)]
        self.u_min = [math.inf] * len(spans)  # the command's range since the reading stood
        self.u_max = [-math.inf] * len(spans)
        self.lost = 0
        self.misses = 0
        self.detail = ""

    def check_measurement(self, y, status: int, gaps: int) -> str | None:
        """A received measurement ``y`` (p,), the rig's status bits, the frames lost/stale
        since the previous one."""
        lim = self.lim
        self.lost = 0
        if status & P.ST_WATCHDOG:
            self.detail = "the rig reports its watchdog fired (no command in time)"
            return "rig-watchdog"
        for i in range(len(y)):
            v = y[i]
            if not math.isfinite(v):
                self.detail = f"measurement {i} is {v}"
                return "sensor-non-finite"
            if v < self.y_lo[i] - 1e-6 or v > self.y_hi[i] + 1e-6:
                self.detail = f"measurement {i} = {v:.6g} outside [{self.y_lo[i]:.6g}, " \
                              f"{self.y_hi[i]:.6g}]"
                return "sensor-out-of-range"
        z = y[lim.position_index]
        if z == self.last_z:
            self.same += 1
            if self.same >= lim.stuck_samples and self.stuck_watch:
                moved = [j for j in range(len(self.u_move))
                         if self.u_max[j] - self.u_min[j] > self.u_move[j]]
                if moved:
                    j = moved[0]
                    self.detail = (f"position reading {z:.6g} m unchanged for {self.same} "
                                   f"samples while command {j} moved over "
                                   f"[{self.u_min[j]:.6g}, {self.u_max[j]:.6g}]")
                    return "sensor-stuck"
        else:
            if not math.isnan(self.last_z):  # a change from an earlier reading: it has moved
                self.stuck_watch = True
            self.same = 0
            for j in range(len(self.u_min)):
                self.u_min[j], self.u_max[j] = math.inf, -math.inf
        self.last_z = z
        if z < lim.z_min or z > lim.z_max:
            self.outside += 1
            if self.outside >= lim.persist:
                self.detail = f"position {z * 1e3:.3f} mm outside [{lim.z_min * 1e3:.3f}, " \
                              f"{lim.z_max * 1e3:.3f}] mm"
                return "envelope"
        else:
            self.outside = 0
        if lim.current_index is not None:
            i = y[lim.current_index]
            if i > lim.i_max:
                self.detail = f"current {i:.3f} A above {lim.i_max:.3f} A"
                return "current-limit"
            self.heat = max(0.0, self.heat + self.Ts * (i * i - lim.i_rated * lim.i_rated))
            if self.heat > self.heat_max:
                self.heat_max = self.heat
            if self.heat > lim.i2t_limit:
                self.detail = f"I^2 t {self.heat:.2f} A^2 s above {lim.i2t_limit:.2f} A^2 s"
                return "coil-heating"
        self.gap = 0.99 * self.gap + gaps
        if self.gap > lim.gap_score:
            self.detail = f"lost or out-of-order rig frames (score {self.gap:.1f} > " \
                          f"{lim.gap_score:g})"
            return "sequence-gap"
        return None

    def check_no_measurement(self) -> str | None:
        """No measurement this sample."""
        self.lost += 1
        self.gap *= 0.99
        if self.lost >= self.lim.host_watchdog:
            self.detail = f"no measurement for {self.lost} periods"
            return "host-watchdog"
        return None

    def check_command(self, u) -> str | None:
        for j in range(len(u)):
            v = u[j]
            if not math.isfinite(v) or v < self.u_lo_checked[j] or v > self.u_hi_checked[j]:
                self.detail = f"command {j} = {v} outside [{self.u_lo[j]}, {self.u_hi[j]}]"
                return "command-limit"
            if v < self.u_min[j]:  # the command's range while the reading stands still
                self.u_min[j] = v
            if v > self.u_max[j]:
                self.u_max[j] = v
        return None

    def check_timing(self, missed: bool) -> str | None:
        self.misses = self.misses + 1 if missed else 0
        if self.misses >= self.lim.max_misses:
            self.detail = f"{self.misses} consecutive missed deadlines"
            return "overrun"
        return None


def _float32_slack(bound: float) -> float:
    """How far past ``bound`` a float64 command may be and round to it or inside it in float32
    (one float32 step of the bound, at least 1e-9; 0 for an infinite bound)."""
    return max(1e-9, 2.0 ** -23 * abs(bound)) if math.isfinite(bound) else 0.0
