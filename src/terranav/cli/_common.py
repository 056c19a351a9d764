"""Helpers shared by the command-line modules (:mod:`terranav.cli`, ``cli_batch``,
``cli_budget``, ``cli_calibrate``, ``cli_tune``): the one-line error exit and the
progress bar. A leaf module (typer and :mod:`terranav.core.exceptions` only), so the
sub-command modules import it instead of importing :mod:`terranav.cli`, which imports
them."""

from __future__ import annotations

from contextlib import contextmanager

import typer

from ..core.exceptions import TerranavError

__all__ = ["fail", "user_errors", "progress_bar", "EXIT_USAGE"]

#: exit status of a user error (bad input, configuration or option)
EXIT_USAGE = 2


def fail(exc) -> None:
    """Print ``terranav: error: <first line of exc>`` on stderr and exit with
    :data:`EXIT_USAGE` (``exc``: an exception or a message)."""
    text = str(exc).strip()
    msg = text.splitlines()[0] if text else type(exc).__name__
    typer.echo(f"terranav: error: {msg}", err=True)
    raise typer.Exit(code=EXIT_USAGE)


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
