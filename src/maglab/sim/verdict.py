"""The verdict of a run: did it levitate *and* track? The one rule every status comes from.

A run that kept the ball off the coil and the floor is judged on a **window** of its samples,
built from the reference alone (so a whole batch shares it):

* the reference is cut into **segments** at its jumps (a change between two samples larger
  than four times the changes on either side: the steps of a staircase, a square wave, the
  10 Hz holds of a stepped sine; the run's start counts as a jump, since a run may start off
  the set point, e.g. from the platform);
* a hold shorter than ``settle_time`` between two jumps does not make a segment of its own:
  such holds (a stepped sine's 0.1 s) and the segment after them are one moving segment; a
  hold that short before the first jump is not judged (the run's start, a lift-off);
* each segment is judged after it **settles**: from ``settle_time`` after its start, or from
  half its length when it is shorter than ``2 settle_time``;
* a segment whose reference does not move is **held**; a smooth reference (a sine) is one
  moving segment, judged from ``settle_time`` on as a tracking window.

On that window, with ``e = r - z`` (true position) and the plant's travel ``T`` (the span of
its position bounds) as the length scale:

* ``oscillation_m``: the largest peak-to-peak of ``e`` over the second half of a held
  segment's judged part (a swing that lasts, not a transient still decaying);
* ``saturation_share``: the share of judged samples where an input is at a bound, and whether
  both bounds of one input were visited (``bang_bang``);
* ``tracking_error_m``: the RMS of ``e`` over the window;
* ``final_error_m``: ``|mean e|`` over the last segment's judged part when it is held (``None``
  when the reference still moves at the end).

Statuses, in this order (the first that applies; every number is reported):
``diverged``, ``stuck-to-coil``, ``levitation-lost`` (the engine's, from the run itself), then
``limit-cycle`` (oscillation above its limit, or saturation above its limit at both bounds of
an input: bang-bang), ``saturated`` (saturation above its limit at one bound: no authority
left), ``not-tracking`` (tracking or final error above its limit), else ``ok``.

The default limits (:class:`VerdictLimits`, fractions of ``T``; inteco's ``T`` = 36.75 mm,
agh's 25 mm, manna's 1 m, the platen's 110 mm): final error 1 %, tracking RMS 3 %,
oscillation 5 % peak to peak (inteco 1.84 mm: the standard PID's noise-driven wobble at 8 mm
is 1.0 mm, the rig's own PID runs 1.4 mm RMS), saturation 25 % of the window, settle time
1 s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from maglab.errors import ParameterError
from maglab.sim.run_numbers import COLUMNS, run_numbers
from maglab.validation import check_record

__all__ = ["VerdictLimits", "DEFAULT_LIMITS", "JudgedWindow", "judged_window", "judge",
           "verdict_of", "judge_runs", "STATUSES", "LOSS_STATUSES", "parse_limits", "describe"]

#: Every status a simulated run can have, the good one first.
STATUSES = ("ok", "not-tracking", "limit-cycle", "saturated", "levitation-lost",
            "stuck-to-coil", "diverged")
#: The statuses the run itself decides (the engine), before the window is judged.
LOSS_STATUSES = ("levitation-lost", "stuck-to-coil", "diverged")


@dataclass(frozen=True)
class VerdictLimits:
    """The limits of an ``ok`` run (see the module docstring).

    Attributes
    ----------
    settle_time : float [s]
        Wait after each reference jump (at most half the segment) before judging.
    final_error : float
        ``|mean e|`` over the last held segment's judged part, as a fraction of the travel.
    tracking_error : float
        RMS of ``e`` over the judged window, as a fraction of the travel.
    oscillation : float
        Peak-to-peak of ``e`` over any held segment's judged part, as a fraction of the travel.
    saturation : float
        Share of the judged samples with an input at a bound (0..1).
    """

    settle_time: float = 1.0
    final_error: float = 0.01
    tracking_error: float = 0.03
    oscillation: float = 0.05
    saturation: float = 0.25

    def __post_init__(self) -> None:
        check_record(self, nonnegative=tuple(asdict(self)))  # finite reals >= 0
        if self.saturation > 1:
            raise ParameterError(f"VerdictLimits.saturation is a share in [0, 1], got "
                                 f"{self.saturation!r}")

    def in_metres(self, travel: float) -> dict:
        """The limits as applied on a plant of ``travel`` [m]: lengths in metres."""
        return {"settle_time_s": float(self.settle_time),
                "final_error_m": float(self.final_error * travel),
                "tracking_error_m": float(self.tracking_error * travel),
                "oscillation_m": float(self.oscillation * travel),
                "saturation_share": float(self.saturation), "travel_m": float(travel)}


DEFAULT_LIMITS = VerdictLimits()

_LIMIT_KEYS = {"settle": ("settle_time", "time"), "settle_time": ("settle_time", "time"),
               "final_error": ("final_error", "share"),
               "tracking_error": ("tracking_error", "share"),
               "oscillation": ("oscillation", "share"), "saturation": ("saturation", "share")}


def parse_limits(text: str | None, base: VerdictLimits = DEFAULT_LIMITS) -> VerdictLimits:
    """``"final_error=2%,saturation=40%,settle=0.5s"`` -> :class:`VerdictLimits` (the shares
    of the travel / of the window as ``N%`` or a plain fraction; ``settle`` in seconds)."""
    from maglab.units import parse_quantity

    values = asdict(base)
    for item in filter(None, (s.strip() for s in (text or "").split(","))):
        key, sep, raw = (part.strip() for part in item.partition("="))
        if not sep or key not in _LIMIT_KEYS or not raw:
            raise ParameterError(
                f"--limits: {item!r} must read NAME=VALUE with NAME one of "
                f"{', '.join(sorted(set(_LIMIT_KEYS) - {'settle_time'}))}, e.g. "
                "final_error=2%,saturation=40%,settle=0.5s")
        field, kind = _LIMIT_KEYS[key]
        try:
            if kind == "time":
                value = parse_quantity(raw, "time", name=f"--limits {key}")
            else:
                value = float(raw[:-1]) / 100.0 if raw.endswith("%") else float(raw)
        except ValueError:
            value = None
        if value is None or not np.isfinite(value) or value < 0:
            raise ParameterError(f"--limits: {key} = {raw!r} must be a number >= 0"
                                 + (" (seconds)" if kind == "time" else " (e.g. 2% or 0.02)"))
        values[field] = value
    return VerdictLimits(**values)


@dataclass(frozen=True)
class JudgedWindow:
    """Which samples are judged: ``parts`` ``((start, stop, held), ...)`` index ranges of the
    settled part of each reference segment; ``mask (steps,)`` their union."""

    parts: tuple[tuple[int, int, bool], ...]
    mask: np.ndarray

    @property
    def last_held(self) -> bool:
        return bool(self.parts) and self.parts[-1][2]


def judged_window(time, reference, *, settle_time: float) -> JudgedWindow:
    """The judged window of a run of samples ``time (N,)`` [s] following ``reference (N,)``
    [m] (see the module docstring)."""
    t = np.asarray(time, dtype=float)
    r = np.asarray(reference, dtype=float)
    N = r.size
    if N == 0:
        return JudgedWindow((), np.zeros(0, dtype=bool))
    Ts = float(t[1] - t[0]) if N > 1 else 0.0
    tiny = 1e-9 * max(float(np.max(np.abs(r))), 1e-6)
    d = np.abs(np.diff(r))
    neighbours = np.maximum(np.concatenate(([0.0], d[:-1])), np.concatenate((d[1:], [0.0])))
    jumps = np.flatnonzero((d > tiny) & (d > 4.0 * neighbours)) + 1
    cuts = [0, *(int(k) for k in jumps), N]
    bounds = [0]
    for q in range(1, len(cuts) - 1):
        # a jump ends a segment unless it ends a hold shorter than settle_time that itself
        # began at a jump: such holds (the rig's stepped sines hold each value 0.1 s) and the
        # segment after them are one moving reference
        a, b = cuts[q - 1], cuts[q]
        short_middle = q >= 2 and t[b] - t[a] < settle_time - 0.5 * Ts
        if not short_middle:
            bounds.append(b)
    bounds = np.array(bounds + [N])
    parts = []
    mask = np.zeros(N, dtype=bool)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        a, b = int(a), int(b)
        length = t[b - 1] - t[a] + Ts
        if a == 0 and b < N and length < settle_time - 0.5 * Ts:
            continue  # a short hold before the first jump: the run's start (a lift-off)
        wait = min(settle_time, 0.5 * length)
        k0 = a + int(np.searchsorted(t[a:b] - t[a], wait - 1e-9 * max(Ts, 1e-9)))
        if k0 >= b:
            continue
        held = bool(np.ptp(r[a:b]) <= tiny)
        parts.append((k0, b, held))
        mask[k0:b] = True
    return JudgedWindow(tuple(parts), mask)


def judge_runs(numbers, *, travel, limits: VerdictLimits = DEFAULT_LIMITS) -> list[dict]:
    """The verdicts of ``L`` runs that kept levitation from their numbers.

    Parameters
    ----------
    numbers : (L, C) :func:`maglab.sim.run_numbers.run_numbers` of the runs on the window
    travel : float or (L,): the plant's travel [m] (the scale of the length limits)

    Returns one dict per run: ``status``, ``final_error_m`` (``None`` when the reference moves
    at the end), ``tracking_error_m``, ``oscillation_m``, ``saturation_share``, ``bang_bang``,
    ``judged_samples`` and ``limits`` (in metres).
    """
    nums = np.atleast_2d(np.asarray(numbers, dtype=float))
    travels = np.broadcast_to(np.asarray(travel, dtype=float), (nums.shape[0],)).tolist()
    return [_run_verdict(row, limits.in_metres(t)) for row, t in zip(nums.tolist(), travels,
                                                                       strict=True)]


_FINAL, _TRACK, _OSC, _SAT, _BOTH, _JUDGED = (COLUMNS.index(c) for c in (
    "final_error_m", "tracking_error_m", "oscillation_m", "saturation_share", "bang_bang",
    "judged_samples"))


def _run_verdict(row: list, lim: dict) -> dict:
    """One run's verdict dict (see :func:`judge_runs`) from its numbers ``row`` (floats, in
    the order of :data:`~maglab.sim.run_numbers.COLUMNS`) and the limits in metres ``lim``."""
    fe = None if row[_FINAL] != row[_FINAL] else row[_FINAL]  # NaN: the reference moves
    track, osc, sat, both = row[_TRACK], row[_OSC], row[_SAT], bool(row[_BOTH])
    if osc > lim["oscillation_m"] or (sat > lim["saturation_share"] and both):
        status = "limit-cycle"
    elif sat > lim["saturation_share"]:
        status = "saturated"
    elif track > lim["tracking_error_m"] or (fe is not None and fe > lim["final_error_m"]):
        status = "not-tracking"
    else:
        status = "ok"
    return {"status": status, "final_error_m": fe, "tracking_error_m": track,
            "oscillation_m": osc, "saturation_share": sat, "bang_bang": both,
            "judged_samples": int(row[_JUDGED]), "limits": lim}


def judge(time, position, reference, inputs, u_min, u_max, *, travel: float,
          base_status: str = "ok", limits: VerdictLimits = DEFAULT_LIMITS,
          window: JudgedWindow | None = None) -> dict:
    """The verdict of one run (see the module docstring): ``base_status`` is the engine's
    (``ok`` or one of :data:`LOSS_STATUSES`, which is kept: the window is still measured).

    ``time, position, reference (N,)``, ``inputs (N, m)``, ``u_min, u_max (m,)``, ``travel``
    [m]; ``window``: :func:`judged_window` of ``time`` and ``reference`` at
    ``limits.settle_time`` when the caller has it (``simulate`` remembers it per reference),
    else computed. Returns the dict of :func:`judge_runs` with ``window_s`` (judged time
    [s])."""
    if base_status not in ("ok",) + LOSS_STATUSES:
        raise ParameterError(f"judge: base status must be ok or one of "
                             f"{', '.join(LOSS_STATUSES)}, got {base_status!r}")
    t = np.asarray(time, dtype=float)
    z = np.asarray(position, dtype=float)
    r = np.asarray(reference, dtype=float)
    Ts = float(t[1] - t[0]) if t.size > 1 else 0.0
    if window is None:
        window = judged_window(t, r, settle_time=limits.settle_time)
    numbers = run_numbers(window, z[None, :], np.asarray(inputs)[None], r, u_min, u_max, Ts=Ts)
    return verdict_of(numbers[0], travel=travel, limits=limits, base_status=base_status, Ts=Ts)


def verdict_of(numbers, *, travel: float, limits: VerdictLimits, base_status: str,
               Ts: float) -> dict:
    """:func:`judge`'s verdict from the run's numbers ``(len(COLUMNS),)``
    (:func:`maglab.sim.run_numbers.run_numbers` or the single run's loop, which computes
    them on its records): the engine's ``base_status`` kept when it is not ``ok``."""
    verdict = _run_verdict(numbers.tolist(), limits.in_metres(travel))
    if base_status != "ok":
        verdict["status"] = base_status
    verdict["window_s"] = verdict.pop("judged_samples") * Ts
    return verdict


def describe(verdict: dict) -> str:
    """One line: the status and the numbers against their limits, e.g. ``limit-cycle:
    oscillation 25 mm p-p (limit 1.25), saturation 34 % (limit 25 %), ...``."""
    lim = verdict["limits"]

    def mm(v):
        return "-" if v is None else f"{v * 1e3:.3g}"

    parts = [f"final error {mm(verdict['final_error_m'])} mm (limit "
             f"{mm(lim['final_error_m'])})",
             f"tracking RMS {mm(verdict['tracking_error_m'])} mm (limit "
             f"{mm(lim['tracking_error_m'])})",
             f"oscillation {mm(verdict['oscillation_m'])} mm p-p (limit "
             f"{mm(lim['oscillation_m'])})",
             f"saturation {verdict['saturation_share']:.0%}"
             f"{' at both bounds' if verdict['bang_bang'] else ''} (limit "
             f"{lim['saturation_share']:.0%})"]
    return f"{verdict['status']}: " + ", ".join(parts) + \
        f" over {verdict.get('window_s', 0.0):.3g} s judged"
