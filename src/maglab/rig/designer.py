"""The designs of a run's online changes (``load_controller``, ``redesign``), computed in a
process of their own.

A design takes up to seconds of Python (an MPC's condensing, a Riccati solve, reading a design
file). On the control server's builder thread, which runs on the loop's core at the ordinary
policy, other processes on that core preempted the thread while it held the interpreter lock,
and the loop woke late waiting for the lock (priority inversion): with two busy processes on
the loop's core, each LQI redesign cost 1-5 late wake-ups over 1 ms and 2-6 missed rows
(``python benchmarks/bench_rig.py --rebuilds 6 --hogs 2 --change redesign --engine runtime``;
a gain change, short and run at ``loading_priority``, none). :class:`DesignWorker` runs
:func:`design_on_rig` in a build worker (:class:`maglab.rig.worker.BuildWorker`: its own
interpreter lock, off the loop's core); the builder thread only pickles the request and
unpickles the controller, at :func:`~maglab.rig.realtime.loading_priority`, and sleeps on the
worker's pipe meanwhile. A request that cannot be sent, and every request after the worker
died, is designed in this process, at the ordinary policy.
"""

from __future__ import annotations

from maglab.errors import ParameterError, RigError
from maglab.rig.worker import BuildWorker, NotSendable

__all__ = ["design_on_rig", "DesignWorker"]


def design_on_rig(plant, target: str, *, estimator: str, position: float | None,
                  overrides: dict | None = None):
    """The controller of an online change of a run on ``plant``: ``target`` (a saved design
    file or a standard design's name) resolved as the run's own designs are
    (:func:`maglab.rig.runner.build_designs`, with the run's ``estimator`` name and design
    ``position`` [m]), or with ``overrides`` the standard design ``target`` with those options
    on top (a redesign; a design file has none). Module-level, so that a worker can run it."""
    if not target:
        raise ParameterError("load_controller: give a design file (path) or a name")
    if overrides:
        from maglab.experiments.designs import CONTROLLER_NAMES, design_controller

        if target not in CONTROLLER_NAMES:
            raise ParameterError(
                f"redesign: the running controller {target!r} is not one of maglab's "
                f"standard designs ({', '.join(CONTROLLER_NAMES)}), so it has no options "
                "to redesign with; load_controller a standard design by name first")
        return design_controller(target, plant, position=position, **overrides)
    from maglab.rig.runner import build_designs

    return build_designs(plant, controller=target, estimator=estimator, position=position)[0]


class DesignWorker:
    """:func:`design_on_rig` for one run, in a build worker started at construction (from the
    run's main thread, before the loop: a process started from the builder thread would begin
    on the loop's core) and stopped by :meth:`close`."""

    def __init__(self, plant, *, estimator: str, position: float | None) -> None:
        from maglab.rig.realtime import loop_cpu

        self.plant, self.estimator, self.position = plant, estimator, position
        self._worker = BuildWorker(preload=(__name__, "maglab.experiments.designs"),
                                   avoid_cpu=loop_cpu())

    def design(self, target: str, overrides: dict | None = None):
        """The new controller (see :func:`design_on_rig`); its errors raised here."""
        from maglab.rig.realtime import loading_priority, ordinary_priority

        args = (self.plant, target)
        kwargs = {"estimator": self.estimator, "position": self.position,
                  "overrides": overrides}
        if self._worker is not None:
            try:
                with loading_priority():  # short here: the thread sleeps on the worker's pipe
                    return self._worker.call(design_on_rig, *args, **kwargs)
            except NotSendable:
                pass
            except RigError:  # the worker died: the run's later designs are made here
                self._worker.close()
                self._worker = None
        with ordinary_priority():
            return design_on_rig(*args, **kwargs)

    def close(self) -> None:
        if self._worker is not None:
            self._worker.close()
