"""The ``mrfetch`` command line: :func:`main` and one module per command."""
from demo.cli.main import main

__all__ = ["main"]
