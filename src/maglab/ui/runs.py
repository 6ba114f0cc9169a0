"""The runs a page shows: those it started (``maglab ui``) or attached to (``rig run --ui``).

:class:`RunManager` starts a run as a separate ``maglab rig run`` process with a control
endpoint on a free loopback port (so the real-time loop has a process of its own and never
shares the interpreter with the web server), or attaches to a run that is already going. It
keeps one :class:`RunInfo` per run: its folder, control address, process, and, once it has
ended, its status and files (``.mat``, ``.csv``, ``.npz``, the JSON sidecar) for download.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from maglab.errors import ParameterError

__all__ = ["DOWNLOADABLE", "RunInfo", "RunManager", "free_loopback_port"]

#: Suffixes of a run's files that the page offers for download.
DOWNLOADABLE = (".mat", ".csv", ".npz", ".json", ".html")


def free_loopback_port() -> int:
    """A TCP port free on 127.0.0.1 right now (the kernel's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class RunInfo:
    """One run the page knows of.

    Attributes
    ----------
    run_id : short name, unique within the page (``run-1``, ...)
    folder : where the run records its files
    control : ``HOST:PORT`` of its control endpoint
    settings : what it runs (plant, controller, estimator, reference, duration)
    process : the ``maglab rig run`` process when the page started it, else None
    status : ``running`` until it ends, then the run's own status (``ok``, ``tripped``, ...)
    result : the run's ``--json`` result once it has ended (when the page started it)
    """

    run_id: str
    folder: Path
    control: str
    settings: dict
    process: subprocess.Popen | None = None
    status: str = "running"
    result: dict | None = None
    started: float = field(default_factory=time.time)
    log: str = ""

    def files(self) -> list[Path]:
        """The run's downloadable files (finished files only, no temporaries)."""
        if not self.folder.is_dir():
            return []
        return sorted(p for p in self.folder.iterdir()
                      if p.is_file() and p.suffix in DOWNLOADABLE and not p.name.startswith("."))

    def as_dict(self) -> dict:
        return {"id": self.run_id, "folder": str(self.folder), "control": self.control,
                "settings": self.settings, "status": self.status,
                "files": [p.name for p in self.files()],
                "trip": (self.result or {}).get("trip"), "started": self.started}


class RunManager:
    """Starts, attaches to and lists runs.

    Parameters
    ----------
    out_root : folder under which each started run gets its own folder (``run-1``, ...)
    defaults : the run settings used where a start request gives none: ``plant`` (preset
        name, or ``plant_file``; ``model``, ``coils``: the Inteco options), ``controller``,
        ``estimator``, ``reference``, ``duration``
        [s], ``liftoff`` (bool)
    python : interpreter that runs ``-m maglab rig run`` (this one by default)
    """

    SETTINGS = ("plant", "plant_file", "model", "coils", "controller", "estimator", "reference",
                "duration", "liftoff")

    def __init__(self, out_root: str | Path, *, defaults: dict | None = None,
                 python: str | None = None) -> None:
        self.out_root = Path(out_root)
        self.defaults = {"plant": "inteco-rig", "controller": "lqi", "estimator": "kf",
                         "reference": "stairs", "duration": 60.0, "liftoff": False,
                         **(defaults or {})}
        self._check(self.defaults)
        self.python = python or sys.executable
        # the cores a run may use (the page's server leaves the loop's: the run gets them all)
        self.cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
        self.runs: dict[str, RunInfo] = {}
        self._lock = threading.Lock()
        self._count = 0

    # ------------------------------------------------------------------ settings
    def _check(self, settings: dict) -> dict:
        unknown = sorted(set(settings) - set(self.SETTINGS))
        if unknown:
            raise ParameterError(f"run settings: unknown {', '.join(unknown)}; allowed "
                                 f"{', '.join(self.SETTINGS)}")
        duration = settings.get("duration")
        if duration is not None:
            if isinstance(duration, bool) or not isinstance(duration, int | float) \
                    or not (0 < float(duration) <= 24 * 3600):
                raise ParameterError(f"duration must be a number of seconds in (0, 86400], "
                                     f"got {duration!r}")
        for key in ("plant", "plant_file", "model", "coils", "controller", "estimator",
                    "reference"):
            value = settings.get(key)
            if value is not None and (not isinstance(value, str) or not value.strip()
                                      or value.startswith("-")):
                raise ParameterError(f"{key} must be a name or a path, got {value!r}")
        return settings

    def next_id(self) -> str:
        with self._lock:
            self._count += 1
            return f"run-{self._count}"

    def running(self) -> RunInfo | None:
        """The run that is going, if any (one at a time)."""
        self.poll()
        return next((r for r in self.runs.values() if r.status == "running"), None)

    # ------------------------------------------------------------------ start / attach
    def command(self, settings: dict, folder: Path, control: str) -> list[str]:
        """The ``maglab rig run`` command line of a start request."""
        s = settings
        plant = f"--plant-file={s['plant_file']}" if s.get("plant_file") else None
        rig = f"virtual:{s['plant']}" if not s.get("plant_file") else "virtual:"
        cmd = [self.python, "-m", "maglab", "rig", "run", "--rig", rig,
               "--controller", s["controller"], "--estimator", s["estimator"],
               "--reference", str(s["reference"]), "--duration", f"{float(s['duration'])}s",
               "--out", str(folder), "--control", control, "--json"]
        if plant:
            cmd.append(plant)
        for option in ("model", "coils"):  # the Inteco plant options, as `maglab rig run`'s
            if s.get(option):
                cmd += [f"--{option}", s[option]]
        if s.get("liftoff"):
            cmd.append("--liftoff")
        return cmd

    def start(self, **settings) -> RunInfo:
        """Start a run as its own process; refuses while another run is going."""
        current = self.running()
        if current is not None:
            raise ParameterError(f"{current.run_id} is still running; stop it first")
        merged = self._check({**self.defaults, **{k: v for k, v in settings.items()
                                                  if v is not None}})
        run_id = self.next_id()
        folder = self.out_root / run_id
        folder.mkdir(parents=True, exist_ok=True)
        control = f"127.0.0.1:{free_loopback_port()}"
        cmd = self.command(merged, folder, control)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        if self.cpus:  # before its imports are done, long before its loop picks a core
            with contextlib.suppress(OSError):
                os.sched_setaffinity(proc.pid, self.cpus)
        info = RunInfo(run_id=run_id, folder=folder, control=control, settings=merged,
                       process=proc)
        with self._lock:
            self.runs[run_id] = info
        threading.Thread(target=self._wait, args=(info,), daemon=True).start()
        return info

    def attach(self, control: str, folder: str | Path, *, settings: dict | None = None) \
            -> RunInfo:
        """Register a run started elsewhere (``maglab rig run --ui``)."""
        info = RunInfo(run_id=self.next_id(), folder=Path(folder), control=str(control),
                       settings=dict(settings or {}))
        with self._lock:
            self.runs[info.run_id] = info
        return info

    def _wait(self, info: RunInfo) -> None:
        assert info.process is not None
        out, err = info.process.communicate()
        info.log = (err or "").strip()[-2000:]
        result = None
        for line in reversed((out or "").strip().splitlines()):
            with contextlib.suppress(ValueError):
                candidate = json.loads(line)
                if isinstance(candidate, dict):
                    result = candidate
                    break
        if result is None:
            with contextlib.suppress(ValueError):
                result = json.loads(out) if out and out.strip().startswith("{") else None
        info.result = result
        status = (result or {}).get("status")
        if not status:
            status = "failed" if info.process.returncode not in (0, 1, 130) else "ended"
        info.status = str(status)

    def mark_ended(self, run_id: str, status: str) -> None:
        """Record the end of an attached run (its ``end`` message)."""
        info = self.runs.get(run_id)
        if info is not None and info.status == "running":
            info.status = str(status)  # a started run's process result confirms it later

    def poll(self) -> None:
        """Nothing to do for started runs (a thread waits on each); kept for symmetry."""

    def stop_all(self, *, timeout: float = 5.0) -> None:
        """SIGINT every run the page started (a safe stop), then wait for them."""
        for info in list(self.runs.values()):
            proc = info.process
            if proc is not None and proc.poll() is None:
                with contextlib.suppress(OSError):
                    proc.send_signal(2)
        deadline = time.monotonic() + timeout
        for info in list(self.runs.values()):
            proc = info.process
            if proc is not None:
                try:
                    proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    proc.kill()

    def get(self, run_id: str) -> RunInfo:
        info = self.runs.get(run_id)
        if info is None:
            raise ParameterError(f"no run {run_id!r}; known: {', '.join(self.runs) or 'none'}")
        return info

    def file(self, run_id: str, name: str) -> Path:
        """A run's file by name, refusing anything outside the run's folder."""
        info = self.get(run_id)
        for p in info.files():
            if p.name == name:
                return p
        raise ParameterError(f"{run_id} has no file {name!r}")
