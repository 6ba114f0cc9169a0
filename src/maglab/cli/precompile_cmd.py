"""``maglab precompile``: compile maglab's kernels into numba's cache, in parallel, ahead of use.

maglab's compiled code (the simulator's loops, the EKF step, the nonlinear laws, NMPC, the
rig's step) is compiled by numba on first use per plant family and kept in the on-disk cache
(``maglab._numba_cache``). A fresh install or an edit of a compiled module pays minutes of
compile time spread over the first commands; this command pays it once, on every core: each
task is a short, real maglab command (a ``simulate``, a ``batch``, a ``rig run`` against the
in-process virtual rig, the Python loop with the UKF) whose compiled kernels then load from
the cache, run by a pool of ``--jobs`` processes, the longest tasks first. ``make test``
runs it before the suite, so the two test workers and every command the tests start share
one compilation.
"""

from __future__ import annotations

import os
import time
from typing import Annotated

import typer

from maglab.errors import MaglabError

__all__ = ["register", "precompile_tasks", "run_precompile"]

#: One preset of each plant family that has a compiled kernel (the kernels are specialised
#: per family; every preset of a family shares them).
KERNEL_PRESETS = ("inteco-rig", "agh", "manna", "magnetoshield")
#: The presets whose default loop's specialised single-run kernel is compiled (one per loop
#: shape, ``simulate --engine specialised``): the two ``tests/test_sim_specialised.py`` runs.
SPECIALISED_PRESETS = ("inteco-rig", "magnetoshield")


def precompile_tasks() -> list[tuple[str, list[str]]]:
    """``(name, argv)`` of every task, longest first (measured cold: the nonlinear laws with
    the EKF, NMPC, the linear MPC, then the loops, their specialised forms, the Python loop
    with the UKF, the rig's step)."""
    tasks: list[tuple[str, list[str]]] = []
    short = ["--duration", "0.02s", "--json"]
    for p in KERNEL_PRESETS:  # the flat laws, the model inversion and the EKF step
        tasks.append((f"nonlinear/{p}", ["simulate", "--plant", p, "--controller", "flatness",
                                         "--estimator", "ekf", *short]))
    for p in KERNEL_PRESETS:  # NMPC's sensitivities, condensing and the QP's kernels
        tasks.append((f"nmpc/{p}", ["simulate", "--plant", p, "--controller", "nmpc", *short]))
    # the linear MPC's step on DAQP (control.mpc_step: the same kernels for every family)
    tasks.append(("mpc/inteco-rig", ["simulate", "--plant", "inteco-rig", "--controller", "mpc",
                                     *short]))
    for p in KERNEL_PRESETS:  # the one-lane loop and the lanes loop
        tasks.append((f"simulate/{p}", ["simulate", "--plant", p, "--engine", "compiled",
                                        *short]))
        tasks.append((f"batch/{p}", ["batch", "--plant", p, "--runs", "2", "--no-progress",
                                     *short]))
    for p in SPECIALISED_PRESETS:  # the default loop's specialised kernel (the suite's)
        tasks.append((f"specialised/{p}", ["simulate", "--plant", p, "--engine",
                                           "specialised", *short]))
    for p in KERNEL_PRESETS:  # the Python loop's compiled RK4 and the UKF's sigma points
        tasks.append((f"python-ukf/{p}", ["simulate", "--plant", p, "--engine", "python",
                                          "--estimator", "ukf", *short]))
    tasks.append(("rig/inteco-rig", ["rig", "run", "--rig", "virtual:inteco-rig",
                                     "--duration", "0.05s", "--json", "--out", "{tmp}"]))
    return tasks


def _run_task(name: str, argv: list[str]) -> tuple[str, int, float, str]:
    """Run one task in this (pool) process, its output discarded: ``(name, exit code,
    seconds, the last line it wrote to stderr)``."""
    import contextlib
    import io
    import tempfile

    from maglab.cli.main import main

    err = io.StringIO()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="maglab-precompile-") as tmp:
        args = [a.replace("{tmp}", os.path.join(tmp, "run")) for a in argv]
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = main(args)
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    return name, code, time.perf_counter() - t0, lines[-1] if lines else ""


def run_precompile(jobs: int, *, on_done=None) -> list[dict]:
    """Run every task of :func:`precompile_tasks` in ``jobs`` processes; a record per task
    (``task``, ``exit_code``, ``seconds``, ``message``) in completion order. ``on_done(record)``
    is called as each ends."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    if not isinstance(jobs, int) or jobs < 1:
        raise MaglabError(f"--jobs must be a whole number of processes >= 1, got {jobs!r}")
    records = []
    context = multiprocessing.get_context("spawn")  # fresh interpreters: no forked numba state
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = [pool.submit(_run_task, name, argv) for name, argv in precompile_tasks()]
        for fut in as_completed(futures):
            name, code, seconds, message = fut.result()
            record = {"task": name, "exit_code": code, "seconds": round(seconds, 2),
                      "message": message if code != 0 else ""}
            records.append(record)
            if on_done is not None:
                on_done(record)
    return records


def register(app: typer.Typer, console) -> None:
    @app.command("precompile")
    def precompile_command(
        jobs: Annotated[int | None, typer.Option(
            "--jobs", help="Processes compiling in parallel (default: the CPU count).",
            show_default=False)] = None,
        as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")]
        = False,
    ) -> None:
        """Compile maglab's kernels for every plant family into the cache, on every core, so
        that the first simulate, batch, estimator or rig run starts at full speed."""
        from maglab.cli.common import dump_json

        n = (os.cpu_count() or 1) if jobs is None else jobs
        t0 = time.perf_counter()

        def progress(record):
            if not as_json:
                state = "ok" if record["exit_code"] == 0 else f"failed: {record['message']}"
                print(f"{record['task']:<24} {record['seconds']:7.1f} s  {state}", flush=True)

        records = run_precompile(n, on_done=progress)
        failed = [r["task"] for r in records if r["exit_code"] != 0]
        wall = time.perf_counter() - t0
        if as_json:
            print(dump_json({"jobs": n, "wall_time": wall, "tasks": records,
                             "status": "failed" if failed else "ok"}))
        else:
            print(f"precompiled {len(records) - len(failed)} of {len(records)} tasks in "
                  f"{wall:.1f} s on {n} processes"
                  + (f"; failed: {', '.join(failed)}" if failed else ""))
        if failed:
            raise typer.Exit(1)
