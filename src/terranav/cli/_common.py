"""Helpers shared by the command-line modules (:mod:`terranav.cli`, ``cli_batch``,
``cli_budget``, ``cli_calibrate``, ``cli_tune``): the one-line error exit, the
progress bar and the conventions every subcommand follows. A leaf module (typer and
:mod:`terranav.core.exceptions` only), so the sub-command modules import it instead of
importing :mod:`terranav.cli`, which imports them.

The conventions (``tests/test_cli_conventions.py`` walks every subcommand and checks them):

* ``-q/--quiet`` (print nothing but errors and warnings) and ``--json`` (a JSON summary on
  stdout and nothing else) on every command; progress bars on stderr;
* errors as one line ``terranav: error: ...`` on stderr, exit 2 for user errors -- also
  click's own (a bad choice, a missing argument, an unknown option: :class:`TerranavGroup`);
* enumerations as choices (``Literal`` annotations), shown as ``[a|b|c]``; every other
  value with a click-style metavar (``PATH``, ``FLOAT``, ``INTEGER``, ``TEXT``; arguments
  by their name): :func:`apply_conventions`.
"""

from __future__ import annotations

import re
import os
import sys
from contextlib import contextmanager

import typer
from typer.core import TyperGroup

from ..core.exceptions import TerranavError

__all__ = ["fail", "user_errors", "progress_bar", "EXIT_USAGE", "TerranavGroup", "apply_conventions",
           "one_line", "QUIET", "JSON"]

#: exit status of a user error (bad input, configuration or option)
EXIT_USAGE = 2


#: the options every command has (tests/test_cli_conventions.py)
QUIET = typer.Option(False, "--quiet", "-q", help="print nothing but errors")
JSON = typer.Option(False, "--json", help="print a JSON summary on stdout (and nothing else)")

# numpy scalar reprs (np.float64(1.5)) that a message may have picked up: the number only
_NUMPY_REPR = re.compile(r"\bnp\.(?:float|int|uint|bool|complex)[0-9_]*\(([^()]*)\)")


def one_line(exc) -> str:
    """The first line of an exception or message, numpy scalar reprs replaced by their
    numbers."""
    text = str(exc).strip()
    msg = text.splitlines()[0] if text else type(exc).__name__
    return _NUMPY_REPR.sub(r"\1", msg)


def fail(exc) -> None:
    """Print ``terranav: error: <first line of exc>`` on stderr and exit with
    :data:`EXIT_USAGE` (``exc``: an exception or a message)."""
    typer.echo(f"terranav: error: {one_line(exc)}", err=True)
    raise typer.Exit(code=EXIT_USAGE)


class TerranavGroup(TyperGroup):
    """The root command group: click's usage errors (a value not among the choices, a
    missing argument, an unknown option) and a :class:`TerranavError` that escapes a
    command end as one line ``terranav: error: <command>: <what>`` on stderr with exit 2,
    not click's three lines of usage; ``terranav`` alone and ``--help`` still print the
    help."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:                          # typer >= 0.2x parses with its own copy of click
            from typer import _click as click
        except ImportError:           # pragma: no cover
            import click

        _plain_arguments(self)
        if os.environ.get(complete_var or "_TERRANAV_COMPLETE"):
            # shell completion (``eval "$(_TERRANAV_COMPLETE=bash_source terranav)"``; zsh_source,
            # fish_source): typer's completion classes are registered only on this path, so a
            # normal start does not pay for them
            from typer import completion as typer_completion

            typer_completion.completion_init()
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, "terranav", complete_var, standalone_mode=False, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except click.exceptions.ClickException as exc:
            msg = one_line(exc.format_message()).replace("Value error, ", "")
            ctx = getattr(exc, "ctx", None)
            where = f"{ctx.command_path}: " if ctx is not None and ctx.command_path else ""
            typer.echo(f"terranav: error: {where}{msg}", err=True)
            sys.exit(EXIT_USAGE)
        except typer.Abort:
            typer.echo("terranav: aborted", err=True)
            sys.exit(1)
        except TerranavError as exc:
            typer.echo(f"terranav: error: {one_line(exc)}", err=True)
            sys.exit(EXIT_USAGE)
        sys.exit(rv if isinstance(rv, int) else 0)


def _no_type(ctx) -> None:
    return None


def _plain_arguments(group) -> None:
    """Arguments listed by their name alone (``CONFIG``), as click does, not with typer's
    type label (``CONFIG <path>``)."""
    for cmd in getattr(group, "commands", {}).values():
        _plain_arguments(cmd)
        for p in getattr(cmd, "params", ()):
            if isinstance(p, typer.core.TyperArgument):
                p.display_type_rich = _no_type


_METAVARS = {"Path": "PATH", "float": "FLOAT", "int": "INTEGER", "str": "TEXT"}


def _metavar(annotation, param_info, name: str) -> str | None:
    """Click-style metavar of a parameter: ``[a|b]`` for a Literal, the argument's name in
    capitals, PATH / FLOAT / INTEGER / TEXT by type; None for flags."""
    import typing

    ann = annotation
    origin = typing.get_origin(ann)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(ann) if a is not type(None)]
        ann = args[0] if len(args) == 1 else ann
        origin = typing.get_origin(ann)
    if origin is list:
        ann = typing.get_args(ann)[0]
        origin = typing.get_origin(ann)
    if origin is typing.Literal:
        return "[" + "|".join(str(c) for c in typing.get_args(ann)) + "]"
    if ann is bool:
        return None
    if isinstance(param_info, typer.models.ArgumentInfo):
        return name.upper()
    return _METAVARS.get(getattr(ann, "__name__", ""), "VALUE")


def apply_conventions(typer_app: typer.Typer) -> None:
    """Give every parameter of every command of ``typer_app`` (and its groups) a
    metavar (:func:`_metavar`) unless it has one, instead of typer's ``<str>`` / ``<float>``
    type names; enumerations are ``Literal`` annotations, shown as ``[a|b|c]``."""
    import inspect
    import typing

    for info in typer_app.registered_commands:
        cb = info.callback
        if cb is None:
            continue
        hints = typing.get_type_hints(cb)
        for name, par in inspect.signature(cb).parameters.items():
            pi = par.default
            if isinstance(pi, typer.models.ParameterInfo) and pi.metavar is None and name in hints:
                pi.metavar = _metavar(hints[name], pi, name)
    for group in typer_app.registered_groups:
        if group.typer_instance is not None:
            apply_conventions(group.typer_instance)


@contextmanager
def user_errors():
    """Turn input/configuration errors (and unreadable files) into one line + exit 2."""
    try:
        yield
    except TerranavError as exc:
        fail(exc)
    except (FileNotFoundError, IsADirectoryError, PermissionError, NotADirectoryError) as exc:
        fail(f"{getattr(exc, 'filename', '') or ''}: {exc.strerror or exc}".lstrip(": "))


@contextmanager
def progress_bar(enabled: bool, description: str):
    """A rich progress bar on stderr driven by ``progress(stage, fraction)`` callbacks
    (``None`` when not ``enabled``)."""
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), console=console, transient=True) as prog:
        task = prog.add_task(description, total=1.0)

        def cb(stage: str, fraction: float):
            prog.update(task, completed=float(fraction), description=f"{description}: {stage}")

        yield cb
