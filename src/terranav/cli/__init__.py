"""The ``terranav`` command line: :mod:`terranav.cli.main` (run, kitti, demo, evaluate,
convert, simulate, config) and one module per subcommand group (``tune``, ``budget``,
``calibrate``, ``batch``), each imported only when its command runs."""

from .main import app

__all__ = ["app"]
