"""A rig run from names, as ``maglab simulate`` takes them, and the virtual rig as a process.

:func:`run_on_rig` resolves the plant (preset or preset file), the controller and estimator
(standard design names or a saved ``.toml`` design, through
:func:`maglab.experiments.runner.build_loop`) and the reference
(:func:`maglab.sim.reference_by_name`), opens the rig by URL, and runs
:func:`maglab.rig.loop.run_loop`. :class:`VirtualRigProcess` starts ``maglab rig virtual`` as
a separate process (UDP on loopback or a pty) and stops it.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from maglab.errors import ParameterError, RigError
from maglab.linear import equilibrium
from maglab.rig.designer import DesignWorker
from maglab.rig.io import open_rig
from maglab.rig.loop import run_loop
from maglab.rig.stepper import RUNTIME_ENGINE

__all__ = ["run_on_rig", "build_designs", "log_stem", "VirtualRigProcess"]


def build_designs(plant, *, controller: str, estimator: str, position: float | None = None,
                  Ts: float | None = None):
    """``(controller, estimator)`` runtime objects, resolved exactly as ``maglab simulate``
    resolves them."""
    from maglab.experiments.runner import Scenario, build_loop

    sc = Scenario(plant=plant.name, controller=controller, estimator=estimator,
                  position=position, Ts=Ts, noise=False)
    loop = build_loop(plant, sc)
    return loop.controller, loop.estimator


def log_stem(controller: str, estimator: str) -> str:
    """The rig's log naming (``lqr_tracking-kf``), so ``maglab replay`` infers the designs."""
    from maglab.ident.rig_logs import LOG_CONTROLLERS, LOG_ESTIMATORS

    c = Path(controller).stem if controller.endswith(".toml") else controller
    inv_c = {v: k for k, v in LOG_CONTROLLERS.items()}
    inv_e = {v: k for k, v in LOG_ESTIMATORS.items()}
    est = inv_e.get(estimator, estimator.replace("-", "_"))
    return f"{inv_c.get(c, c.replace('-', '_'))}-{est}"


def run_on_rig(rig_url: str, *, plant, controller: str, estimator: str,
               reference: str | None = None,
               duration: float | None = None, liftoff: bool = False, out=None,
               control: str | None = None, position: float | None = None,
               open_timeout: float = 5.0, realtime: bool = True, on_ready=None,
               console_line=None, limits=None, watchdog: int = 20,
               safety: dict | None = None, engine=None, plant_options: dict | None = None,
               trace=None):
    """One real-time run (see the module docstring); returns a :class:`~maglab.rig.loop.RigRun`.

    ``watchdog``: periods without a measurement before the host gives the rig up, also
    requested as the rig's own watchdog (no command for that many periods); ``safety``:
    further :class:`~maglab.rig.safety.SafetyLimits` overrides (e.g. ``max_misses``);
    ``engine``: the step provider (:data:`~maglab.rig.stepper.RUNTIME_ENGINE` by default;
    ``maglab.export.rig_engine.rig_engine("c")`` runs the exported C); ``plant_options``:
    the Inteco ``model``/``coils`` options of a ``virtual:PRESET`` rig's plant;
    ``reference``: a name, ``file:PATH`` or a constant such as ``10mm``; ``None``, the
    plant family's standard test (:func:`maglab.experiments.designs.default_reference`, as
    ``maglab simulate``); ``trace``: :func:`~maglab.rig.loop.run_loop`'s per-sample
    instants."""
    from maglab.experiments.designs import default_reference
    from maglab.sim import reference_by_name

    engine = RUNTIME_ENGINE if engine is None else engine
    if not callable(getattr(engine, "make", None)):
        raise ParameterError(f"run_on_rig: engine must be a step engine (maglab.rig.stepper."
                             f"RUNTIME_ENGINE, maglab.export.rig_engine.rig_engine('c')), got "
                             f"{engine!r}")
    reference = default_reference(plant) if reference is None else reference
    ref = reference_by_name(reference)
    duration = float(getattr(ref, "duration", 10.0) if duration is None else duration)
    ctrl, est = build_designs(plant, controller=controller, estimator=estimator,
                              position=position)

    designer = None

    def rebuild(*, path=None, name=None, overrides=None):
        target = path or name
        return designer.design(target, overrides), target

    op = equilibrium(plant, position=float(ref(0.0)))
    stepper = engine.make(plant, ctrl, est, x0=op.x, u_init=op.u)
    try:
        if control is not None:  # online changes are designed in a process of their own
            # (rig.designer), started here, from the main thread, before the loop
            designer = DesignWorker(plant, estimator=estimator, position=position)
        stepper.warm_up(plant.h(op.x, op.u), float(ref(0.0)))
        rig = open_rig(rig_url, watchdog_periods=watchdog, plant_options=plant_options)
        try:
            rig.open(open_timeout)
            design = {"controller": controller, "estimator": estimator,
                      "reference": reference, "engine": engine.name, "stepper": stepper.kind,
                      "position": position}
            return run_loop(rig, plant, stepper, ref, duration=duration, out_dir=out,
                            control=control, liftoff=liftoff, design=design,
                            build_controller=None if designer is None else rebuild,
                            limits=limits, realtime=realtime,
                            safety={"host_watchdog": watchdog, **(safety or {})},
                            stem=log_stem(controller, estimator), on_ready=on_ready,
                            console_line=console_line, trace=trace)
        finally:
            rig.close()
    finally:
        try:
            stepper.close()
        finally:
            if designer is not None:
                designer.close()


class VirtualRigProcess:
    """``maglab rig virtual PRESET`` as a child process: ``url`` is where it listens
    (``udp://127.0.0.1:PORT`` or ``serial://PTY``). Use as a context manager.

    ``ready=False`` returns as soon as the process is started; :meth:`wait_ready` then reads
    its address (several rigs started first and waited for after start up together)."""

    def __init__(self, preset: str = "inteco-rig", *, pty: bool = False, args=(),
                 start_timeout: float = 30.0, python: str | None = None,
                 ready: bool = True) -> None:
        cmd = [python or sys.executable, "-m", "maglab", "rig", "virtual", preset]
        cmd += ["--pty"] if pty else ["--listen", "udp://127.0.0.1:0"]
        cmd += list(args)
        env = dict(os.environ)
        import tempfile

        self.log = tempfile.TemporaryFile(mode="w+")  # stderr: never a full pipe
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self.log, text=True,
                                     env=env)
        self.url = None
        self.start_timeout = start_timeout
        if ready:
            self.wait_ready()

    def wait_ready(self) -> str:
        """Wait for the process to print where it listens; its ``url``."""
        if self.url is not None:
            return self.url
        deadline = time.monotonic() + self.start_timeout
        lines = []
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"(udp://\S+|serial://\S+)", line)
            if m:
                self.url = m.group(1)
                break
        if self.url is None:
            self.stop()
            self.log.seek(0)
            err = self.log.read()
            raise RigError(f"the virtual rig did not start: {''.join(lines)} {err}".strip())
        return self.url

    def stop(self, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
