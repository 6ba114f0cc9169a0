"""The ``maglab`` command line (typer). Errors print one line and exit 2; no traceback.

:func:`main` runs every command through one guard (:func:`_guarded`), so that no command has
to repeat it:

* before the command's work, each output option of :data:`maglab.cli.common.OUTPUT_OPTIONS`
  is checked (a folder where a file is written, a file where a folder is, a FIFO or device,
  an unwritable place, an input, an existing file without ``--force``), and every argument
  naming an existing FIFO, socket or device is refused without opening it (a FIFO would block
  the command for ever);
* each of those commands gets ``--force`` (replace existing output files) and each command of
  :data:`~maglab.cli.common.LIMITED_COMMANDS` ``--max-memory`` / ``--max-work``
  (:mod:`maglab.limits`, for that command);
* what escapes a command becomes one line on stderr: maglab's errors, ``ValueError``,
  ``TypeError``, every ``OSError`` (naming the path), the foreign exceptions of a malformed
  input file (CSV, zip/npz, MAT, end of file, bad encoding) and ``MemoryError`` exit 2; an
  interrupt (SIGINT, SIGTERM) exits 130 / 143 after the atomic writers removed their
  temporary files; anything else is a bug, reported in one line with exit 1
  (``MAGLAB_DEBUG=1`` shows its traceback).
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import os
import signal
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from maglab.cli.tables import terminal_width
from maglab.errors import DataFormatError, MaglabError
from maglab.plants.preset_file import preset_journal

__all__ = ["app", "main"]

app = typer.Typer(
    name="maglab",
    help="maglab: model, analyse and control magnetic levitation rigs.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
# the width of the terminal, or COLUMNS (also when piped), or a default (maglab.cli.tables)
console = Console(width=terminal_width())


def _register_commands() -> None:
    """Add every sub-command: each ``maglab.cli.<name>_cmd`` module has ``register(app)``."""
    import importlib
    import pkgutil

    import maglab.cli as package

    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda i: i.name):
        if info.name.endswith("_cmd"):
            importlib.import_module(f"maglab.cli.{info.name}").register(app, console)


def maglab_version() -> str:
    """The installed distribution's version (importlib.metadata), else ``maglab.__version__``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("maglab")
    except PackageNotFoundError:  # a source tree on PYTHONPATH
        import maglab

        return maglab.__version__


def _print_version(value: bool) -> None:
    if value:
        print(f"maglab {maglab_version()}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", callback=_print_version, is_eager=True,
        help="Print maglab's version and exit.")] = False) -> None:
    """maglab: model, analyse and control magnetic levitation rigs."""


def _summaries_on_one_line(group: typer.Typer) -> None:
    """Each command's summary in the listing of ``maglab --help`` (and of a group's): the first
    paragraph of its help, its line breaks joined (typer's rich listing keeps the docstring's
    line breaks, which cut the summaries mid-sentence)."""
    import inspect

    for info in group.registered_commands:
        text = info.help or inspect.getdoc(info.callback) or ""
        if info.short_help is None and text:
            info.short_help = " ".join(text.split("\n\n")[0].split())
    for sub in group.registered_groups:
        _summaries_on_one_line(sub.typer_instance)


_register_commands()
_summaries_on_one_line(app)


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _usage_errors() -> tuple[type[BaseException], ...]:
    """Usage-error classes of the parser typer runs on (click, or typer's vendored copy)."""
    classes: list[type[BaseException]] = [typer.TyperException]
    try:  # typer < 0.20 runs on click proper
        import click

        classes.append(click.ClickException)
    except ImportError:
        pass
    return tuple(classes)


def _exits() -> tuple[type[BaseException], ...]:
    classes: list[type[BaseException]] = [typer.Exit]
    try:
        import click

        classes.append(click.exceptions.Exit)
    except ImportError:
        pass
    return tuple(classes)


def _input_errors() -> tuple[type[BaseException], ...]:
    """Foreign exception classes that mean a malformed input file (not a bug of maglab)."""
    import csv
    import zipfile

    classes: list[type[BaseException]] = [csv.Error, zipfile.BadZipFile, UnicodeError,
                                          DataFormatError]
    with contextlib.suppress(ImportError):
        from scipy.io.matlab import MatReadError

        classes.append(MatReadError)
    return tuple(classes)


# ------------------------------------------------------------------------- the command guard
class _Interrupted(BaseException):  # noqa: N818 (a signal, not an error)
    """SIGINT / SIGTERM on its way out of a command: a ``BaseException`` like
    ``KeyboardInterrupt`` (no ``except Exception`` swallows it, the atomic writers remove
    their temporary files), but not one typer turns silently into exit code 130."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


def _path_values(value) -> list[str]:
    """The path-like strings in a parameter value (lists included; ``file:PATH`` unwrapped)."""
    items = value if isinstance(value, list | tuple) else [value]
    out = []
    for v in items:
        if isinstance(v, Path):
            out.append(str(v))
        elif isinstance(v, str) and v:
            out.append(v[5:] if v.startswith("file:") else v)
    return out


def _check_outputs(name: str, kwargs: dict, force: bool) -> None:
    """The checks of :data:`~maglab.cli.common.OUTPUT_OPTIONS` and the refusal of FIFOs,
    sockets and devices among the arguments; before the command's work."""
    from maglab.cli.common import COMMAND_INPUT_FILES, INPUT_FILE_OPTIONS, OUTPUT_OPTIONS
    from maglab.outputs import (
        check_input_file,
        check_output_folder,
        check_output_path,
        refuse_special_file,
    )

    outputs = OUTPUT_OPTIONS.get(name, {})
    inputs = [p for key, value in kwargs.items() if key not in outputs
              for p in _path_values(value)]
    existing = [p for p in inputs if os.path.lexists(p)]
    for p in existing:
        refuse_special_file(p, what="input")
    for key in (*INPUT_FILE_OPTIONS, *COMMAND_INPUT_FILES.get(name, ())):
        value = kwargs.get(key)
        if isinstance(value, str | Path) and not str(value).startswith("rig:"):
            check_input_file(value, what="input")
    for key, (kind, suffixes) in outputs.items():
        value = kwargs.get(key)
        if value is None:
            continue
        what = f"--{key.replace('_', '-')}"
        if kind == "folder":
            check_output_folder(value, inputs=existing, what=f"{what} folder")
        else:
            check_output_path(value, suffixes=suffixes, inputs=existing, force=force,
                              what=f"{what} file")


@contextlib.contextmanager
def _limits(max_memory: str | None, max_work: str | None):
    """``--max-memory`` / ``--max-work`` as the environment of :mod:`maglab.limits` for one
    command (checked first, restored after)."""
    from maglab import limits

    saved = {k: os.environ.get(k) for k in (limits.MEMORY_VARIABLE, limits.WORK_VARIABLE)}
    try:
        if max_memory is not None:
            limits.parse_bytes(max_memory, name="--max-memory")
            os.environ[limits.MEMORY_VARIABLE] = max_memory
        if max_work is not None:
            limits.parse_seconds(max_work, name="--max-work")
            os.environ[limits.WORK_VARIABLE] = max_work
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


_FORCE_PARAM = ("force", Annotated[bool, typer.Option(
    "--force", help="Replace existing output files (never an input of the command).")])
_LIMIT_PARAMS = (
    ("max_memory", Annotated[str | None, typer.Option(
        "--max-memory", help="Memory limit of this command, e.g. 4GB (default "
        "MAGLAB_MAX_MEMORY, else half the physical memory; inf: none).")]),
    ("max_work", Annotated[str | None, typer.Option(
        "--max-work", help="Limit of the estimated computing time, e.g. 1h (default "
        "MAGLAB_MAX_WORK, else 600s; inf: none).")]),
)


def _guarded(name: str, callback):
    """``callback`` with the checks before its work, ``--force`` and the limit options added
    to its signature where :mod:`maglab.cli.common` lists it, ``EOFError`` made a maglab
    error (click would turn it into an "Abort")."""
    from maglab.cli.common import FORCE, LIMITED_COMMANDS, OUTPUT_OPTIONS

    signature = inspect.signature(callback, eval_str=True)
    names = set(signature.parameters)
    extra = []
    injected_force = name in OUTPUT_OPTIONS and "force" not in names
    if injected_force:
        extra.append(_FORCE_PARAM + (False,))
    limited = name in LIMITED_COMMANDS
    if limited:
        extra += [p + (None,) for p in _LIMIT_PARAMS]

    @functools.wraps(callback)
    def run(**kwargs):
        force = kwargs.pop("force") if injected_force else bool(kwargs.get("force", False))
        max_memory = kwargs.pop("max_memory", None) if limited else None
        max_work = kwargs.pop("max_work", None) if limited else None
        token = FORCE.set(force)
        try:
            with _limits(max_memory, max_work):
                _check_outputs(name, kwargs, force)
                return callback(**kwargs)
        except EOFError as exc:
            raise DataFormatError(f"unexpected end of file ({exc or 'truncated input'})") \
                from None
        except KeyboardInterrupt:
            raise _Interrupted(130) from None
        finally:
            FORCE.reset(token)

    params = list(signature.parameters.values()) + [
        inspect.Parameter(key, inspect.Parameter.KEYWORD_ONLY, default=default,
                          annotation=annotation) for key, annotation, default in extra]
    run.__signature__ = signature.replace(parameters=params)
    run.__annotations__ = {**{p.name: p.annotation for p in params},
                           "return": signature.return_annotation}
    run._maglab_guarded = True
    return run


def _install_guard(typer_app: typer.Typer, prefix: str = "") -> None:
    """Put :func:`_guarded` around every command of ``typer_app`` and its sub-apps (once)."""
    for info in typer_app.registered_commands:
        if info.callback is None or getattr(info.callback, "_maglab_guarded", False):
            continue
        name = (prefix + " " + (info.name or info.callback.__name__)).strip()
        info.callback = _guarded(name, info.callback)
    for group in typer_app.registered_groups:
        sub = group.typer_instance
        if sub is not None:
            _install_guard(sub, (prefix + " " + (group.name or sub.info.name or "")).strip())


_install_guard(app)


def _describe_os_error(exc: OSError) -> str:
    """One line naming the path(s) of an ``OSError`` and the system's reason."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    names = [str(n) for n in (exc.filename, getattr(exc, "filename2", None)) if n is not None]
    if str(exc) and not exc.strerror and not names:
        return str(exc)
    return f"{' -> '.join(names)}: {reason}" if names else reason


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM unwinds like SIGINT (the atomic writers remove their temporary files)."""
    def handler(signum, frame):
        raise _Interrupted(143)

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (a test runner's worker): leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _error(message: str) -> None:
    print(f"maglab: error: {_one_line(message)}", file=sys.stderr)


@functools.cache
def _command():
    """The click command of ``app``, built once per process (typer takes ~0.2 s to build it;
    click keeps no state in it between invocations)."""
    return typer.main.get_command(app)


def _report_preset_file(preset) -> None:
    """The one-line provenance of each preset file a command loads, on stderr (the full one
    is in ``--json``: ``preset_files``)."""
    print(f"maglab: plant file {_one_line(preset.summary())}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``maglab`` console script; returns the exit code."""
    command = _command()
    args = sys.argv[1:] if argv is None else list(argv)
    if not args:
        args = ["--help"]
    try:
        from maglab.plants.registry import load_plugins

        load_plugins()  # a user's own plant families (MAGLAB_PLUGINS), before any command
        with _sigterm_as_interrupt(), preset_journal(on_read=_report_preset_file):
            result = command.main(args=args, prog_name="maglab", standalone_mode=False)
    except _exits() as exc:
        code = int(getattr(exc, "exit_code", 0) or 0)
        if code == 130:  # typer's form of an interrupt while parsing
            print("maglab: interrupted", file=sys.stderr)
        return code
    except (KeyboardInterrupt, _Interrupted) as exc:
        print("maglab: interrupted", file=sys.stderr)
        return getattr(exc, "code", 130)
    except typer.Abort as exc:  # click's form of KeyboardInterrupt
        cause = exc.__cause__ or exc.__context__
        print("maglab: interrupted" if isinstance(cause, KeyboardInterrupt | _Interrupted)
              else "maglab: aborted", file=sys.stderr)
        return getattr(cause, "code", 130)
    except _usage_errors() as exc:  # bad option, missing argument, bad value
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        _error(message)
        return 2
    except (MaglabError, ValueError, TypeError) as exc:
        _error(str(exc))
        return 2
    except OSError as exc:
        _error(_describe_os_error(exc))
        return 2
    except _input_errors() as exc:
        _error(f"malformed input: {exc}")
        return 2
    except MemoryError:
        _error("out of memory; lower the request (MAGLAB_MAX_MEMORY bounds what maglab "
               "starts)")
        return 2
    except Exception as exc:
        if os.environ.get("MAGLAB_DEBUG"):
            raise
        _error(f"internal error {type(exc).__name__}: {exc} (a bug of maglab; "
               "MAGLAB_DEBUG=1 shows the traceback)")
        return 1
    return result if isinstance(result, int) else 0


if __name__ == "__main__":
    sys.exit(main())
