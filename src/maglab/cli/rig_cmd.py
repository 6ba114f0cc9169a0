"""``maglab rig``: run a design on a rig in real time, the virtual rig, tuning, recovery.

``maglab rig virtual PRESET --listen udp://127.0.0.1:PORT | --pty`` (a separate process),
``maglab rig run --rig URL ...``, ``maglab rig tune ADDR ...``, ``maglab rig recover DIR``,
``maglab rig demo [PRESET]``. Exit status of ``run``: 0 ``ok``, 1 ``tripped``/``rig-lost``,
130 ``interrupted``; bad input 2.
"""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path
from typing import Annotated

import typer

from maglab.cli.common import (
    CoilsOption,
    JsonOption,
    ModelOption,
    PlantFileOption,
    dump_json,
    length,
    load_plant,
    plant_options,
)
from maglab.cli.tables import TextTable, print_table
from maglab.errors import ParameterError
from maglab.units import parse_quantity

__all__ = ["register"]

#: ``--engine`` of ``rig run`` and ``rig demo`` (:func:`maglab.export.rig_engine.rig_engine`).
EngineOption = Annotated[str, typer.Option(
    "--engine", help="runtime (maglab's own step: numba over linear forms, Python otherwise) "
                     "or c (the design exported to C, compiled, loaded with cffi).")]


def _duration(text: str | None, name: str) -> float | None:
    if text is None:
        return None
    value = parse_quantity(text, "time", name=name)
    if not value > 0:
        raise ParameterError(f"{name} must be > 0, got {text!r}")
    return value


def _print_run(console, run) -> None:

    if run.realtime.get("line"):
        console.print(run.realtime["line"])
    tm = run.timing
    t = TextTable(f"rig run: {run.status}")
    for col in ("samples", "misses", "wake p99 [us]", "compute p99 [us]", "rtt p99 [us]",
                "RMS error [mm]"):
        t.add_column(col.replace("[", "["), align="right")

    def f(d, key="p99"):
        v = d.get(key)
        return "-" if v is None else f"{v:.1f}"

    rms = run.metrics.get("rms_error")
    t.add_row(str(tm["samples"]), str(tm["misses"]), f(tm["wake_latency_us"]),
              f(tm["compute_us"]), f(tm["rtt_us"]), "-" if rms is None else f"{rms * 1e3:.3f}")
    print_table(console, t)
    if run.trip:
        console.print(f"trip: {run.trip['reason']} at t = {run.trip['t']:.3f} s "
                      f"({run.trip.get('detail', '')})")
    if run.stop:
        console.print(f"stopped: {run.stop['reason']} at t = {run.stop['t']:.3f} s")
    for e in run.tuning:
        what = e.get("gains") or e.get("controller") or e.get("reference")
        options = f" with {json.dumps(e['overrides'])}" if e.get("overrides") else ""
        console.print(f"tuning at k = {e['k']}: {e['kind']} {json.dumps(what)}{options}")
    for path in run.files:
        console.print(f"wrote {path}")


def _payload(run) -> dict:
    return {**run.as_dict(), "files": run.files}


def register(app: typer.Typer, console) -> None:
    rig = typer.Typer(name="rig", no_args_is_help=True,
                      help="Real-time runs on a rig or the virtual rig; tuning; recovery.")
    app.add_typer(rig, name="rig")

    @rig.command("virtual")
    def virtual_command(
        preset: Annotated[str, typer.Argument(help="Plant preset of the virtual rig.")
                          ] = "inteco-rig",
        plant_file: PlantFileOption = None,
        model_option: ModelOption = None,
        coils: CoilsOption = None,
        as_json: JsonOption = False,
        listen: Annotated[str | None, typer.Option(
            help="udp://127.0.0.1:PORT (port 0: any free one).")] = None,
        pty: Annotated[bool, typer.Option("--pty", help="Serve on a pseudo-terminal.")] = False,
        fault: Annotated[list[str] | None, typer.Option(
            "--fault", help="sensor-stuck@T, sensor-nan@T, drop=P%, delay=Dms, reorder=P%, "
                            "disconnect@T, force-kick=N@T (repeatable).")] = None,
        seed: Annotated[int, typer.Option(min=0, help="Noise and fault seed.")] = 1,
        duration: Annotated[str | None, typer.Option(help="Stop after this wall time.")
                            ] = None,
        x0: Annotated[str | None, typer.Option(
            "--x0", help="Where the ball is held until the first command (e.g. 10mm) or "
                         "'platform'.")] = None,
        platform: Annotated[str | None, typer.Option(help="Platform height, e.g. 18mm.")
                            ] = None,
        watchdog: Annotated[int, typer.Option(help="Rig watchdog [periods].")] = 20,
        noise: Annotated[str, typer.Option(help="Sensor noise: on or off.")] = "on",
        realtime: Annotated[bool, typer.Option(help="SCHED_FIFO, affinity, mlock if allowed.")
                            ] = True,
        cpu: Annotated[int | None, typer.Option(
            help="CPU to pin to (default: the last, where `rig run` pins its loop).")] = None,
    ) -> None:
        """Serve a virtual rig (plant in wall-clock time) on the wire protocol."""
        from maglab.cli.simulate_cmd import on_off
        from maglab.rig.faults import parse_faults
        from maglab.rig.realtime import enter_realtime
        from maglab.rig.transport import PtyServer, UdpServer, parse_udp
        from maglab.rig.virtual import VirtualRig, serve

        if (listen is None) == (not pty):
            raise ParameterError("rig virtual: give exactly one of --listen udp://HOST:PORT or "
                                 "--pty")
        plant = load_plant(preset if plant_file is None else None, plant_file=plant_file,
                           model=model_option, coils=coils)
        faults = parse_faults(fault)
        hold = None if x0 is None else ("platform" if x0 == "platform" else
                                        length(x0, name="--x0"))
        model = VirtualRig(plant, seed=seed, x0=hold, watchdog_periods=watchdog,
                           platform=length(platform, name="--platform") if platform else None,
                           faults=faults, noise=bool(on_off(noise, name="--noise")))
        if pty:
            transport = PtyServer()
            address = f"serial://{transport.slave_path}"
        else:
            host, port = parse_udp(listen, who="--listen")
            if host not in ("127.0.0.1", "::1", "localhost"):
                console.print(f"note: listening on {host}, not loopback")
            transport = UdpServer(host, port)
            address = transport.address
        stop = {"flag": False}

        def on_signal(_s, _f):
            stop["flag"] = True

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        model.warm_up()
        # Same core as the loop by default: the rig preempts the waiting loop at once (no
        # cross-core wake-up), and a stall of that core stalls both, which the rig's clock
        # then skips (see maglab.rig.virtual.serve) instead of dropping the ball.
        rt = enter_realtime(priority=60, cpu=cpu) if realtime else None
        # with --json stdout is one JSON object at the end; the address line goes to stderr
        print(f"virtual rig {model.name} listening on {address} (period {model.Ts * 1e3:g} ms, "
              f"watchdog {model.watchdog_periods} periods)", flush=True,
              file=sys.stderr if as_json else sys.stdout)
        if rt is not None:
            print(rt.line(), file=sys.stderr, flush=True)
        stats = serve(model, transport, duration=_duration(duration, "--duration"),
                      should_stop=lambda: stop["flag"])
        transport.close()
        if as_json:
            print(dump_json({"rig": model.name, "address": address, "period": model.Ts,
                             "stats": stats}), flush=True)
        else:
            print(f"virtual rig stopped: {json.dumps(stats)}", flush=True)

    @rig.command("run")
    def run_command(
        rig_url: Annotated[str, typer.Option("--rig", help="udp://HOST:PORT, "
                                             "serial:///dev/X?baud=N or virtual:PRESET.")],
        controller: Annotated[str, typer.Option(help="Controller name or .toml.")] = "lqi",
        estimator: Annotated[str, typer.Option(help="Estimator name.")] = "kf",
        reference: Annotated[str | None, typer.Option(
            help="Reference name, file:PATH or 10mm (default: the plant family's standard "
                 "test, as simulate).")] = None,
        duration: Annotated[str | None, typer.Option(help="Run length, e.g. 10s.")] = None,
        liftoff: Annotated[bool, typer.Option("--liftoff", help="Start from the platform.")
                           ] = False,
        out: Annotated[str | None, typer.Option(help="Run directory for the recording.")
                       ] = None,
        control: Annotated[str | None, typer.Option(
            help="Control endpoint, e.g. 127.0.0.1:7700 (JSON lines).")] = None,
        plant: Annotated[str | None, typer.Option(help="Plant model preset.")] = None,
        plant_file: PlantFileOption = None,
        model_option: ModelOption = None,
        coils: CoilsOption = None,
        at: Annotated[str | None, typer.Option("--at", help="Design point, e.g. 10mm.")] = None,
        watchdog: Annotated[int, typer.Option(
            help="Host watchdog and requested rig watchdog [periods].")] = 20,
        as_json: Annotated[bool, typer.Option("--json", help="JSON on stdout.")] = False,
        engine: EngineOption = "runtime",
        ui: Annotated[bool, typer.Option(
            "--ui", help="Serve the live scope and tuning page (its own process); its URL "
                         "is the first line printed.")] = False,
        ui_port: Annotated[int, typer.Option("--port", help="Port of the page (0: any).")
                           ] = 0,
        ui_host: Annotated[str, typer.Option(
            "--host", help="Address of the page; beyond loopback a token is required.")
        ] = "127.0.0.1",
        ui_linger: Annotated[str | None, typer.Option(
            "--ui-linger", help="With --ui: how long the page keeps serving the run after it "
                                "ends (its files, its report), e.g. 10min; 0: it closes with "
                                "the run. Default: until Ctrl-C.")] = None,
    ) -> None:
        """Run a design on a rig in real time (absolute deadlines, safety, recording)."""
        from maglab.export.rig_engine import rig_engine
        from maglab.rig.runner import run_on_rig

        step_engine = rig_engine(engine)

        preset = plant or (rig_url[len("virtual:"):] if rig_url.startswith("virtual:")
                           else "inteco-rig")
        model = load_plant(preset if plant_file is None else None, plant_file=plant_file,
                           model=model_option, coils=coils)
        if ui_linger is not None and not ui:
            raise ParameterError("--ui-linger: only with --ui (how long the page stays after "
                                 "the run)")
        linger = _linger_seconds(ui_linger) if ui else 0.0

        page = {"process": None, "url": None}
        if ui:
            import tempfile

            from maglab.ui.runs import free_loopback_port

            control = control or f"127.0.0.1:{free_loopback_port()}"
            out = out or tempfile.mkdtemp(prefix="maglab-rig-")

        def ready(state, server):
            if ui and server is not None:
                page["process"], url = _start_page(server.address, out, ui_host, ui_port,
                                                   f"{controller} + {estimator}")
                page["url"] = url
                print(url, flush=True)
            if server is not None:  # on stderr with --json: stdout stays one JSON document
                print(f"control endpoint on {server.address}", flush=True,
                      file=sys.stderr if as_json else sys.stdout)

        try:
            run = run_on_rig(rig_url, plant=model, controller=controller,
                             estimator=estimator, reference=reference,
                             duration=_duration(duration, "--duration"),
                             liftoff=liftoff, out=out, control=control,
                             position=length(at, name="--at") if at else None,
                             on_ready=ready, watchdog=watchdog, engine=step_engine,
                             plant_options=plant_options(model=model_option, coils=coils))
        except BaseException:
            _close_page(page["process"])
            raise
        if as_json:
            print(dump_json(_payload(run)), flush=True)
        else:
            _print_run(console, run)
        if page["process"] is not None:
            _linger(page["process"], page["url"], linger,
                    out=sys.stderr if as_json else sys.stdout)
        raise typer.Exit(run.exit_code)

    @rig.command("tune")
    def tune_command(
        address: Annotated[str, typer.Argument(help="The run's control endpoint HOST:PORT.")],
        reference: Annotated[str | None, typer.Option(help="New set point, e.g. 12mm.")] = None,
        set_: Annotated[list[str] | None, typer.Option("--set", help="Gain, e.g. kp=-160.")
                        ] = None,
        controller: Annotated[str | None, typer.Option(help="Switch to this design.")] = None,
        redesign: Annotated[list[str] | None, typer.Option(
            "--redesign", help="The running design again with this option, e.g. R=0.5, "
            "Q=[25000,0,0.16] or horizon=30 (the value as JSON, else a string).")] = None,
        stop: Annotated[bool, typer.Option("--stop", help="Safe stop of the run.")] = False,
        as_json: Annotated[bool, typer.Option("--json", help="JSON on stdout.")] = False,
    ) -> None:
        """Change a running loop's reference, gains or design, or stop it."""
        from maglab.rig.tune import request

        chosen = [x for x in (reference, set_, controller, redesign, stop or None) if x]
        if len(chosen) != 1:
            raise ParameterError("rig tune: give exactly one of --reference, --set, "
                                 "--controller, --redesign, --stop")
        if reference is not None:
            msg = {"op": "set_reference", "value": length(reference, name="--reference")}
        elif set_:
            msg = {"op": "set_gains",
                   "gains": _name_values(set_, "--set", float, "NAME=NUMBER, e.g. kp=-160")}
        elif redesign:
            msg = {"op": "redesign", "overrides": _name_values(
                redesign, "--redesign", _json_or_text, "NAME=VALUE, e.g. R=0.5")}
        elif controller is not None:
            key = "path" if controller.endswith(".toml") else "name"
            target = str(Path(controller).resolve()) if key == "path" else controller
            msg = {"op": "load_controller", key: target}
        else:
            msg = {"op": "stop"}
        # a new design is built (and with --engine c compiled) before the loop takes it
        answer = request(address, msg, timeout=5.0 if msg["op"] == "stop" else 120.0)
        if as_json:
            print(dump_json(answer))
        elif answer.get("ok"):
            console.print(f"{msg['op']}: applied at sample {answer.get('k')} "
                          f"(t = {answer.get('t', 0):.3f} s)")
        if not answer.get("ok"):
            raise ParameterError(f"rig tune: {answer.get('error')}")

    @rig.command("recover")
    def recover_command(
        directory: Annotated[str, typer.Argument(help="Run directory of a crashed run.")],
        as_json: Annotated[bool, typer.Option("--json", help="JSON on stdout.")] = False,
    ) -> None:
        """Finalize the files of a run whose loop died (kill -9): every flushed sample."""
        from maglab.rig.recorder import recover

        files, summary = recover(directory)
        if as_json:
            print(dump_json({**summary, "files": files}))
            return
        console.print(f"recovered {summary['duration_recorded']:.3f} s of samples")
        for f in files:
            console.print(f"wrote {f}")

    @rig.command("demo")
    def demo_command(
        preset: Annotated[str, typer.Argument(help="Plant preset.")] = "inteco-rig",
        controller: Annotated[str, typer.Option(help="Controller.")] = "lqi",
        estimator: Annotated[str, typer.Option(help="Estimator.")] = "kf",
        reference: Annotated[str | None, typer.Option(
            help="Reference (default: the plant family's standard test).")] = None,
        duration: Annotated[str, typer.Option(help="Run length.")] = "8s",
        out: Annotated[str | None, typer.Option(help="Run directory.")] = None,
        engine: EngineOption = "runtime",
        plant_file: PlantFileOption = None,
        model_option: ModelOption = None,
        coils: CoilsOption = None,
        as_json: JsonOption = False,
    ) -> None:
        """Start a virtual rig process, run a design on it with live numbers, stop both."""
        import tempfile

        from maglab.export.rig_engine import rig_engine
        from maglab.rig.runner import VirtualRigProcess, run_on_rig

        step_engine = rig_engine(engine)
        model = load_plant(preset if plant_file is None else None, plant_file=plant_file,
                           model=model_option, coils=coils)
        # the virtual rig process integrates the same plant: the same options
        rig_args = [*(["--plant-file", str(Path(plant_file).resolve())] if plant_file else []),
                    *(["--model", model_option] if model_option else []),
                    *(["--coils", coils] if coils else [])]
        outdir = out or tempfile.mkdtemp(prefix="maglab-rig-demo-")
        say = (lambda text: print(text, file=sys.stderr, flush=True)) if as_json else \
            console.print
        from maglab.experiments.designs import default_reference

        reference = default_reference(model) if reference is None else reference
        say(f"starting the virtual rig ({model.name}) ...")
        with VirtualRigProcess(preset, args=rig_args) as vr:
            say(f"virtual rig on {vr.url}; running {controller} + {estimator} on {reference} "
                f"for {duration} ({step_engine.name} engine)")

            def live(state, row):
                c = state.col
                z = row[c[f"y_{state.meas[0]}"]]
                print(f"\r t = {row[1]:6.2f} s   r = {row[2] * 1e3:6.2f} mm   "
                      f"z = {z * 1e3:6.2f} mm   u = {row[c['u_' + state.cmds[0]]]:.3f}   "
                      f"misses {state.misses}   ", end="", file=sys.stderr, flush=True)

            run = run_on_rig(vr.url, plant=model, controller=controller, estimator=estimator,
                             reference=reference, duration=_duration(duration, "--duration"),
                             out=outdir, console_line=live, engine=step_engine)
        print(file=sys.stderr)
        if as_json:
            print(dump_json(_payload(run)))
            raise typer.Exit(run.exit_code)
        _print_run(console, run)
        if run.files:
            console.print(f"replay it: maglab replay {run.files[0]}")
        raise typer.Exit(run.exit_code)


def _linger_seconds(text: str | None) -> float:
    """``--ui-linger``: None -> until Ctrl-C (inf), ``0`` -> none, else a duration [s]."""
    if text is None:
        return float("inf")
    value = parse_quantity(text, "time", name="--ui-linger")
    if not value >= 0:
        raise ParameterError(f"--ui-linger must be >= 0 (a duration such as 10min), got {text!r}")
    return float(value)


def _linger(proc, url: str, seconds: float, *, out) -> None:
    """Keep the page serving the ended run for ``seconds`` (inf: until Ctrl-C or SIGTERM),
    saying so, then close it. Ends early if the page's process does."""
    import subprocess

    if seconds > 0 and proc.poll() is None:
        until = "Ctrl-C to close it" if seconds == float("inf") else \
            f"for {seconds:g} s (Ctrl-C closes it sooner)"
        print(f"the page keeps serving this run, its files and its report at {url}: {until}",
              file=out, flush=True)
        old = signal.signal(signal.SIGTERM, signal.default_int_handler)
        try:
            proc.wait(None if seconds == float("inf") else seconds)
        except (KeyboardInterrupt, subprocess.TimeoutExpired):
            pass
        finally:
            signal.signal(signal.SIGTERM, old)
    _close_page(proc)
    print("page closed", file=out, flush=True)


def _close_page(proc) -> None:
    import subprocess

    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _start_page(control: str, folder, host: str, port: int, label: str):
    """``python -m maglab.ui --attach CONTROL`` in its own process (the loop's process never
    serves the page) and session (a Ctrl-C in the terminal stops the run, not the page: the
    page then keeps serving the run, see :func:`_linger`; it ends with this process);
    returns it and the page's URL (its first line)."""
    import subprocess

    proc = subprocess.Popen([sys.executable, "-m", "maglab.ui", "--attach", control,
                             "--folder", str(folder), "--host", host, "--port", str(port),
                             "--label", label], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    url = (proc.stdout.readline() or "").strip()
    if not url.startswith("http"):
        proc.kill()
        raise ParameterError(f"rig run --ui: the page did not start (got {url!r})")
    return proc, url


def _name_values(items: list[str], option: str, parse, form: str) -> dict:
    """``NAME=VALUE`` items of ``option`` as a dict, each value through ``parse`` (a
    ``ValueError`` from it, like a missing name or value, refused naming ``form``)."""
    values = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip() or not value.strip():
                raise ValueError(item)
            values[name.strip()] = parse(value)
        except ValueError:
            raise ParameterError(f"{option} {item!r}: expected {form}") from None
    return values


def _json_or_text(value: str):
    """A ``--redesign`` value as JSON when it is (``0.5``, ``[25000, 0, 0.16]``, ``30``),
    else the string (``osqp``)."""
    try:
        return json.loads(value)
    except ValueError:
        return value.strip()
