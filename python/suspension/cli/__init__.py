"""The ``suspension`` command line (:func:`main`); one module per subcommand. Library code never imports it."""

from __future__ import annotations

from .main import main

__all__ = ["main"]
