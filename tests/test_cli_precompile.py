"""``maglab precompile``: its tasks are real commands of the CLI, run for real in a pool."""

from __future__ import annotations

import typer

from maglab.cli.main import _command, main
from maglab.cli.precompile_cmd import KERNEL_PRESETS, _run_task, precompile_tasks
from maglab.plants import get_plant
from maglab.plants.compiled import kernel_spec


def test_every_task_is_a_valid_command_line():
    root = _command()
    for name, argv in precompile_tasks():
        words = [a.replace("{tmp}", "/tmp/x") for a in argv]
        ctx = typer.Context(root)
        group, sub = root, words
        while isinstance(group, typer.core.TyperGroup) and sub and not sub[0].startswith("-"):
            group, sub = group.get_command(ctx, sub[0]), sub[1:]
        assert group is not None, name
        group.make_context(name, list(sub))  # parses and checks every option, runs nothing


def test_the_presets_cover_every_family_with_a_kernel_once():
    kinds = [type(kernel_spec(get_plant(p))[0]).__name__ for p in KERNEL_PRESETS]
    assert len(set(kinds)) == len(kinds) == 4, kinds


def test_a_task_runs_the_command_and_reports_its_exit_code():
    name, code, seconds, message = _run_task("batch/manna", dict(precompile_tasks())["batch/manna"])
    assert (name, code, message) == ("batch/manna", 0, "") and seconds > 0
    bad = _run_task("bad", ["simulate", "--plant", "no-such-plant"])
    assert bad[1] == 2 and "no-such-plant" in bad[3]


def test_jobs_below_one_is_refused_in_one_line(capsys):
    assert main(["precompile", "--jobs", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--jobs" in err and ">= 1" in err
