"""Hostile input against every command (issue 13): each case is an argv, the exit code and a
fragment the one error line must contain.

Every case runs in this process through :func:`maglab.cli.main.main` (seconds for all of
them) and must be refused before any work: no traceback, exactly one line on stderr, exit 2,
and nothing written (the working folder and the input folder are unchanged). The cases are
built from the command tree itself (every option that takes a value, without one; every
integer option given a word; every output option of :data:`maglab.cli.common.OUTPUT_OPTIONS`
pointed at a folder / a file / a FIFO / a device / ``/proc`` / a wrong suffix / an existing
file / an input; every input given a FIFO, a device and a missing path) plus hand-written ones
(resource limits, malformed design, reference and data files, bad quantities).

Placeholders in the argv: ``{in}`` the input folder of the module's fixtures, ``{new}`` a path
that does not exist yet (in a folder that does), ``{fifo}``, ``{dev}`` (a character device
made with ``mknod`` beside the other inputs: the system's ``/dev/full`` is never a target), and
the fixture files below.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
import typer

from maglab.cli.common import LIMITED_COMMANDS, OUTPUT_OPTIONS
from maglab.cli.main import app, main

# ------------------------------------------------------------------------------- the commands


def _leaves(cmd, prefix=""):
    subs = getattr(cmd, "commands", None)
    if subs is None:
        yield prefix.strip(), cmd
        return
    for name, sub in subs.items():
        yield from _leaves(sub, f"{prefix} {name}")


COMMANDS = dict(_leaves(typer.main.get_command(app)))

#: What makes each command's argv parse (its required arguments and options); values that do
#: not run anything by themselves.
PREFIX = {
    "design": ["design", "lqr", "inteco-rig"],
    "replay": ["replay", "{log}"],
    "campaign plan": ["campaign", "plan", "{campaign}"],
    "campaign run": ["campaign", "run", "{campaign}", "--store", "{new}"],
    "campaign status": ["campaign", "status", "{dir}"],
    "campaign report": ["campaign", "report", "{dir}"],
    "campaign query": ["campaign", "query", "{dir}"],
    "export c": ["export", "c", "--controller", "{lqr}", "--out", "{new}"],
    "identify all": ["identify", "all", "{ident}"],
    "identify sensor": ["identify", "sensor", "{file}"],
    "identify noise": ["identify", "noise", "{file}"],
    "identify inductance": ["identify", "inductance", "{dir}"],
    "identify current-loop": ["identify", "current-loop", "{file}"],
    "identify force": ["identify", "force", "{dir}"],
    "identify levitation": ["identify", "levitation", "{dir}"],
    "identify greybox": ["identify", "greybox", "{log}"],
    "identify validate": ["identify", "validate", "{dir}"],
    "rig run": ["rig", "run", "--rig", "virtual:inteco-rig"],
    "rig tune": ["rig", "tune", "127.0.0.1:9"],
    "rig recover": ["rig", "recover", "{dir}"],
}


def prefix(name: str) -> list[str]:
    return PREFIX.get(name, name.split())


def _value_options(cmd):
    return [p for p in cmd.params if p.opts[0].startswith("--") and not p.is_flag]


def _annotation(p) -> str:
    a = p.type_descriptor.annotation
    return getattr(a, "__name__", str(a))


#: The options and arguments that name a file or folder the command reads.
INPUTS = {
    "simulate": ["--plant-file {X}", "--controller {X}", "--estimator {X}",
                 "--reference file:{X}"],
    "design": ["--plant-file {X}"],
    "analyze": ["--plant-file {X}"],
    "compare": ["--plant-file {X}"],
    "batch": ["--plant-file {X}", "--controller {X}", "--reference file:{X}"],
    "replay": ["--plant-file {X}"],
    "zones": ["--plant-file {X}"],
    "identify all": ["--closed-loop {X}", "--pwm-file {X}"],
    "identify sensor": ["--compare {X}"],
    "identify pwm": ["--file {X}"],
    "identify agh": ["--sensor {X} --current {file} --inductance {file} --mass 58g "
                     "--out {new}.toml"],
    "identify greybox": ["--plant-file {X}"],
    "identify validate": ["--plant-file {X}"],
    "export c": ["--estimator {X}"],
    "rig run": ["--controller {X}", "--reference file:{X}", "--plant-file {X}"],
    "rig virtual": ["--plant-file {X}"],
    "rig demo": ["--plant-file {X}"],
}
#: Commands whose inputs are their positional arguments (replaced whole).
POSITIONAL_INPUTS = {
    "simulate": ["simulate", "{X}"],
    "replay": ["replay", "{X}"],
    "identify sensor": ["identify", "sensor", "{X}"],
    "identify noise": ["identify", "noise", "{X}"],
    "identify current-loop": ["identify", "current-loop", "{X}"],
    "identify all": ["identify", "all", "{X}"],
    "identify levitation": ["identify", "levitation", "{X}"],
    "identify force": ["identify", "force", "{X}"],
    "identify inductance": ["identify", "inductance", "{X}"],
    "identify greybox": ["identify", "greybox", "{X}"],
    "campaign plan": ["campaign", "plan", "{X}"],
    "campaign status": ["campaign", "status", "{X}"],
    "rig recover": ["rig", "recover", "{X}"],
}


def _input_argv(name: str, spec: str, value: str) -> list[str]:
    if spec == "{X}":
        return [a if a != "{X}" else value for a in POSITIONAL_INPUTS.get(name, [name, "{X}"])]
    return prefix(name) + spec.replace("{X}", value).split()


# ------------------------------------------------------------------------------- the cases
CASES: list[tuple[str, list[str], int, str]] = []


def case(case_id: str, argv, code: int, fragment: str) -> None:
    CASES.append((case_id, list(argv), code, fragment))


# every option that takes a value, given none; every integer option given a word
for _name, _cmd in COMMANDS.items():
    case(f"{_name}/unknown-option", prefix(_name) + ["--no-such-option"], 2,
         "no such option")
    for _p in _value_options(_cmd):
        _flag = _p.opts[0]
        case(f"{_name}/{_flag}/no-value", prefix(_name) + [_flag], 2, "requires an argument")
        if _annotation(_p) in ("int", "float"):
            case(f"{_name}/{_flag}/word", prefix(_name) + [_flag, "twelve"], 2,
                 f"invalid value for '{_flag}'")

# every output option at a hostile place
for _name, _outputs in OUTPUT_OPTIONS.items():
    for _key, (_kind, _suffixes) in _outputs.items():
        _flag = f"--{_key}"
        _argv = prefix(_name)
        if _name == "export c":  # --out is in the prefix
            _argv = ["export", "c", "--controller", "{lqr}"]
        elif _name == "campaign run":
            _argv = ["campaign", "run", "{campaign}"]
        _ext = _suffixes[0] if _suffixes else ".txt"
        if _kind == "folder":
            for _label, _value, _frag in (
                    ("a-file", "{file}", "is a file"),
                    ("under-a-file", "{file}/sub", "is not a folder"),
                    ("fifo", "{fifo}", "is a FIFO"),
                    ("device", "{dev}", "character device"),
                    ("proc", "/proc/maglab-no-such/out", "cannot be written")):
                case(f"{_name}/{_flag}/{_label}", _argv + [_flag, _value], 2, _frag)
        else:
            for _label, _value, _frag in (
                    ("folder", "{dir}", "refusing the suffix" if _suffixes else "is a folder"),
                    ("folder-with-suffix", "{dir_like}" + _ext, "is a folder"),
                    ("fifo", "{fifo}", "refusing the suffix" if _suffixes else "FIFO"),
                    ("device", "{dev}", "refusing the suffix"),
                    ("proc", "/proc/maglab-no-such" + _ext, "cannot be written"),
                    ("wrong-suffix", "{new}.mat", "refusing the suffix"),
                    ("exists", "{existing}" + _ext, "exists; pass --force"),
                    ("under-a-file", "{file}/x" + _ext, "is not a folder")):
                case(f"{_name}/{_flag}/{_label}", _argv + [_flag, _value], 2, _frag)

# every input given a FIFO, a device, a missing path
for _name, _specs in INPUTS.items():
    for _spec in _specs:
        _label = _spec.split()[0] if _spec != "{X}" else "arg"
        for _what, _value, _frag in (("fifo", "{fifo}", "is a FIFO"),
                                     ("device", "{dev}", "character device")):
            case(f"{_name}/{_label}/{_what}", _input_argv(_name, _spec, _value), 2, _frag)
for _name in POSITIONAL_INPUTS:
    for _what, _value, _frag in (("fifo", "{fifo}", "is a FIFO"),
                                 ("device", "{dev}", "character device")):
        case(f"{_name}/arg/{_what}", _input_argv(_name, "{X}", _value), 2, _frag)
for _name, _argv, _frag in (
        ("simulate", ["simulate", "{missing}.toml"], "nosuch"),
        ("simulate", ["simulate", "--plant-file", "{missing}.toml"], "nosuch"),
        ("simulate", ["simulate", "--controller", "{missing}.toml"], "nosuch"),
        ("simulate", ["simulate", "--estimator", "{missing}.toml"], "nosuch"),
        ("simulate", ["simulate", "--reference", "file:{missing}.csv"], "nosuch"),
        ("design", ["design", "lqr", "--plant-file", "{missing}.toml"], "nosuch"),
        ("analyze", ["analyze", "--plant-file", "{missing}.toml"], "nosuch"),
        ("batch", ["batch", "--plant-file", "{missing}.toml"], "nosuch"),
        ("replay", ["replay", "{missing}.mat"], "nosuch"),
        ("zones", ["zones", "--plant-file", "{missing}.toml"], "nosuch"),
        ("identify all", ["identify", "all", "{missing}"], "nosuch"),
        ("identify all", ["identify", "all", "{ident}", "--pwm-file", "{missing}.csv"],
         "nosuch"),
        ("identify sensor", ["identify", "sensor", "{missing}.mat"], "nosuch"),
        ("identify pwm", ["identify", "pwm", "--file", "{missing}.csv"], "nosuch"),
        ("identify levitation", ["identify", "levitation", "{missing}"], "nosuch"),
        ("identify greybox", ["identify", "greybox", "{missing}.mat"], "nosuch"),
        ("campaign plan", ["campaign", "plan", "{missing}.toml"], "nosuch"),
        ("campaign status", ["campaign", "status", "{missing}"], "nosuch"),
        ("export c", ["export", "c", "--controller", "{missing}.toml", "--out", "{new}"],
         "nosuch"),
        ("rig recover", ["rig", "recover", "{missing}"], "nosuch"),
):
    case(f"{_name}/missing/{' '.join(_argv[1:])[-40:]}", _argv, 2, _frag)

# hand-written: resource limits, malformed files, bad quantities and names
for _case_id, _argv, _frag in (
        ("limits/simulate-Ts-1ns", "simulate --Ts 1e-9 --duration 1s", "over the limit"),
        ("limits/simulate-duration-1e9", "simulate --duration 1e9", "of memory, over the limit"),
        ("limits/simulate-duration-1e9s-python",
         "simulate --duration 1e9s --engine python", "over the limit"),
        ("limits/simulate-max-memory", "simulate --duration 100s --max-memory 1MB",
         "over the limit of 1 MB"),
        ("limits/simulate-max-work", "simulate --duration 1000s --max-work 1ms",
         "of computing, over the limit"),
        ("limits/simulate-bad-max-memory", "simulate --max-memory lots",
         "--max-memory must be a memory size"),
        ("limits/simulate-bad-max-work", "simulate --max-work -1h", "--max-work must be"),
        ("limits/batch-runs-1e8", "batch --runs 100000000", "over the limit"),
        # a batch streams its per-run results (bounded memory): the work bounds it here
        ("limits/batch-runs-1e6-long", "batch --runs 1000000 --duration 100s",
         "over the limit"),
        ("limits/batch-traces-1e5-long",
         "batch --runs 100000 --duration 100s --traces {new}/t.npz",
         "over the limit"),
        ("limits/compare-duration", "compare --duration 1e8s --controllers lqi "
         "--estimators kf --references stairs", "over the limit"),
        ("limits/design-mpc-horizon-10000", "design mpc inteco-rig --horizon 10000",
         "over the limit"),
        ("limits/design-mpc-control-horizon", "design mpc inteco-rig --horizon 100000 "
         "--control-horizon 100000", "over the limit"),
        ("limits/zones-duration", "zones --duration 1e6s", "of memory, over the limit"),
        ("limits/zones-resolution", "zones --resolution 1e-12mm --scan-step 1e-9mm",
         "of computing, over the limit"),
        ("files/design-without-K", "simulate --controller {noK}", "[gains]: missing key 'K'"),
        ("files/design-without-gains", "simulate --controller {nogains}",
         "missing key 'K'"),
        ("files/export-design-without-K", "export c --controller {noK} --out {new}",
         "missing key 'K'"),
        ("files/design-not-toml", "simulate --controller {bad}.toml", "not valid TOML"),
        ("files/reference-extra-column", "simulate --reference file:{ref_extra}",
         "'extra' is not a reference column"),
        ("files/reference-ragged", "simulate --reference file:{ref_ragged}", "line 3"),
        ("files/reference-empty", "simulate --reference file:{empty}.csv", "empty"),
        ("files/reference-folder", "simulate --reference file:{dir}", "dir"),
        ("files/reference-folder-csv", "simulate --reference file:{dir_like}.csv",
         "dir_like.csv"),
        ("files/log-folder", "replay {dir_like}.mat --controller lqi --estimator kf",
         "dir_like.mat"),
        ("files/log-garbage-mat", "replay {garbage}.mat --controller lqi --estimator kf",
         "garbage.mat"),
        ("files/log-extra-column", "replay {log_extra} --controller lqi --estimator kf",
         "'extra' is not a log column"),
        ("files/pwm-extra-column", "identify pwm --file {pwm_extra}", "pwm_extra.csv"),
        ("files/scenario-unknown-key", "simulate {scenario_bad}",
         "unknown key plannt (did you mean 'plant'?)"),
        ("files/campaign-not-toml", "campaign plan {bad}.toml", "bad.toml"),
        ("files/ident-out-over-a-measurement", "identify all {ident} --out {ident}/force/01.mat",
         "refusing the suffix"),
        ("files/ident-out-over-an-input", "identify all {ident} --out {ident}/force/old.toml "
         "--force", "is an input"),
        ("files/design-save-over-plant-file",
         "design lqr --plant-file {preset} --save {preset} --force", "is an input"),
        ("files/greybox-out-over-plant-file",
         "identify greybox {log} --plant-file {preset} --out {preset} --force", "is an input"),
        ("values/simulate-duration-word", "simulate --duration abc", "--duration"),
        ("values/simulate-duration-kg", "simulate --duration 3kg", "--duration"),
        ("values/simulate-Ts-negative", "simulate --Ts -1ms", "--Ts"),
        ("values/simulate-Ts-zero", "simulate --Ts 0s", "--Ts"),
        ("values/simulate-at-kg", "simulate --at 10kg", "--at"),
        ("values/simulate-noise", "simulate --noise maybe", "--noise must be on or off"),
        ("values/simulate-engine", "simulate --engine warp", "--engine must be one of"),
        ("values/simulate-unknown-controller", "simulate --controller nope", "nope"),
        ("values/simulate-unknown-reference", "simulate --reference nope", "nope"),
        ("values/simulate-unknown-plant", "simulate --plant nope", "nope"),
        ("values/design-unknown-method", "design nope inteco-rig", "nope"),
        ("values/design-unknown-preset", "design lqr nope", "nope"),
        ("values/design-Ts-zero", "design lqr inteco-rig --Ts 0", "--Ts"),
        ("values/design-bad-Q", "design lqr inteco-rig --Q a,b,c", "--Q"),
        ("values/analyze-at-word", "analyze inteco-rig --at far", "--at"),
        ("values/analyze-method", "analyze inteco-rig --method magic", "--method"),
        ("values/compare-study", "compare --study nope", "nope"),
        ("values/zones-sensors", "zones --sensors psychic", "psychic"),
        ("values/batch-runs-zero", "batch --runs 0", "runs"),
        ("values/batch-spread", "batch --spread m=lots", "m=lots"),
        ("values/replay-no-design", "replay {log_unnamed}", "--controller"),
        ("values/export-prefix", "export c --controller {lqr} --out {new} --prefix 9bad",
         "prefix"),
        ("values/rig-run-bad-url", "rig run --rig ftp://x", "ftp://x"),
        ("values/ui-bad-duration", "ui --duration forever", "forever"),
):
    case(_case_id, _argv.split(), 2, _frag)

IDS = [c[0] for c in CASES]
assert len(set(IDS)) == len(IDS), sorted({i for i in IDS if IDS.count(i) > 1})


def test_there_are_at_least_300_cases_over_every_command():
    assert len(CASES) >= 300
    covered = {c[0].split("/")[0] for c in CASES}
    assert set(COMMANDS) <= covered, set(COMMANDS) - covered


def test_every_output_option_is_declared():
    """A command option named like an output (out, save, plot, plots, store) is in
    OUTPUT_OPTIONS, so the guard checks it before the work."""
    names = {"out", "save", "plot", "plots", "store"}
    found = {(n, p.name) for n, cmd in COMMANDS.items() for p in cmd.params
             if p.name in names and p.opts[0].startswith("--")}
    declared = {(n, k) for n, opts in OUTPUT_OPTIONS.items() for k in opts}
    assert found == declared
    for name in OUTPUT_OPTIONS:
        assert "--force" in {o for p in COMMANDS[name].params for o in p.opts}, name
    for name in LIMITED_COMMANDS:
        flags = {o for p in COMMANDS[name].params for o in p.opts}
        assert {"--max-memory", "--max-work"} <= flags, name


# ------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """The input folder: good and malformed files, a FIFO, a device (``mknod``: root only;
    the device cases are skipped otherwise)."""
    import tomllib

    import numpy as np
    import tomli_w

    from maglab.plants import get_plant
    from maglab.plants.preset_file import write_preset_file

    d = tmp_path_factory.mktemp("hostile-inputs")
    (d / "dir").mkdir()
    (d / "dir_like.csv").mkdir()
    (d / "dir_like.mat").mkdir()
    (d / "dir_like.toml").mkdir()
    (d / "dir_like.png").mkdir()
    (d / "dir_like.html").mkdir()
    (d / "file").write_text("a plain file\n")
    (d / "empty.csv").write_text("")
    (d / "bad.toml").write_text("this is = = not toml [\n")
    (d / "garbage.mat").write_bytes(b"\x00garbage" * 50)
    for ext in (".toml", ".png", ".html"):
        (d / f"existing{ext}").write_text("keep me\n")
    os.mkfifo(d / "fifo")
    dev = d / "dev"
    try:
        os.mknod(dev, stat.S_IFCHR | 0o666, os.makedev(1, 7))  # a /dev/full of our own
    except (PermissionError, OSError):
        dev = None
    assert main(["design", "lqr", "inteco-rig", "--save", str(d / "lqr.toml")]) == 0
    doc = tomllib.loads((d / "lqr.toml").read_text())
    del doc["gains"]["K"]
    (d / "noK.toml").write_text(tomli_w.dumps(doc))
    del doc["gains"]
    (d / "nogains.toml").write_text(tomli_w.dumps(doc))
    write_preset_file(d / "preset.toml", get_plant("inteco-rig"), name="mine")
    (d / "ref_extra.csv").write_text("t,r,extra\n0,0.01,1\n1,0.012,2\n")
    (d / "ref_ragged.csv").write_text("t,r\n0,0.01\n1,0.012,5\n")
    (d / "pwm_extra.csv").write_text("U,V,W\n0,0,1\n1,2,3\n")
    header = "t_s,r_m,z_m,I1_A,U1"
    rows = "\n".join(f"{k * 1e-3},0.01,0.01,0.8,0.3" for k in range(20))
    (d / "log_extra.csv").write_text(header + ",extra\n" + "\n".join(
        r + ",1" for r in rows.splitlines()) + "\n")
    (d / "log_unnamed.csv").write_text(header + "\n" + rows + "\n")
    (d / "lqr_tracking-kf.csv").write_text(header + "\n" + rows + "\n")
    (d / "scenario_bad.toml").write_text('plannt = "inteco-rig"\n')
    (d / "campaign.toml").write_text('name = "c"\n')
    ident = d / "ident"
    (ident / "force").mkdir(parents=True)
    (ident / "force" / "01.mat").write_bytes(b"measurement")
    (ident / "force" / "old.toml").write_text("a = 1\n")
    np.zeros(1)  # numpy imported for the fixture's users
    return {"in": d, "dev": dev}


def _fill(arg: str, d: Path, dev, new: Path) -> str:
    names = {"{in}": d, "{new}": new, "{fifo}": d / "fifo", "{dev}": dev,
             "{file}": d / "file", "{dir}": d / "dir", "{dir_like}": d / "dir_like",
             "{existing}": d / "existing", "{missing}": d / "nosuch", "{lqr}": d / "lqr.toml",
             "{noK}": d / "noK.toml", "{nogains}": d / "nogains.toml", "{bad}": d / "bad",
             "{empty}": d / "empty", "{garbage}": d / "garbage", "{preset}": d / "preset.toml",
             "{ref_extra}": d / "ref_extra.csv", "{ref_ragged}": d / "ref_ragged.csv",
             "{pwm_extra}": d / "pwm_extra.csv", "{log_extra}": d / "log_extra.csv",
             "{log_unnamed}": d / "log_unnamed.csv", "{log}": d / "lqr_tracking-kf.csv",
             "{scenario_bad}": d / "scenario_bad.toml", "{campaign}": d / "campaign.toml",
             "{ident}": d / "ident"}
    for key, value in names.items():
        if key in arg:
            if value is None:
                pytest.skip("no character device here (mknod needs root)")
            arg = arg.replace(key, str(value))
    return arg


def _tree(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): (p.stat().st_size if p.is_file() else -1)
            for p in folder.rglob("*") if not stat.S_ISFIFO(p.lstat().st_mode)}


@pytest.mark.parametrize(("argv", "code", "fragment"), [c[1:] for c in CASES], ids=IDS)
def test_hostile_input_is_one_line_and_exit_2(argv, code, fragment, inputs, tmp_path,
                                              monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "200")
    d = inputs["in"]
    new = tmp_path / "new-output"
    args = [_fill(a, d, inputs["dev"], new) for a in argv]
    before_in, before_work = _tree(d), _tree(tmp_path)
    try:
        rc = main(args)
    except SystemExit as exc:  # pragma: no cover - main returns its code
        rc = exc.code
    captured = capsys.readouterr()
    err = captured.err
    assert "Traceback" not in err and "Traceback" not in captured.out
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == code, (args, rc, err)
    assert len(lines) == 1, (args, err)
    assert fragment.lower() in lines[0].lower(), (args, lines[0])
    assert lines[0].startswith("maglab: error: "), lines[0]
    assert _tree(d) == before_in, "an input was changed"
    assert _tree(tmp_path) == before_work, "a file was written"
    assert not new.exists()
