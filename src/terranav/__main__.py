"""``python -m terranav``: the ``terranav`` command line."""


def main() -> None:
    """Run the command line (imported here: the package root sits below the CLI's layer)."""
    from .cli import app

    app(prog_name="terranav")


if __name__ == "__main__":  # pragma: no cover
    main()
