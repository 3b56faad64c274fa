"""The seed's section IV, end to end (docs/reproduce.md).

* :mod:`.config` -- the options with the seed's values (:data:`DEFAULTS`) and their checks;
* :mod:`.run` -- :func:`run_reproduction` / :func:`reproduce`: design, bump runs, analysis;
* :mod:`.report` -- report.json and report.md: the seed's claims beside ours;
* :mod:`.figures` -- the PNG figures (the seed's Fig. 2-8 and three more).

The heavy modules load when first used, so that the command line can read
:data:`DEFAULTS` without importing numpy or the solvers.
"""

from __future__ import annotations

import importlib
from typing import Any

from .config import DEFAULTS, METAVARS, OPTION_HELP, SEED_CLAIMS, check_config

__all__ = [
    "reproduce",
    "run_reproduction",
    "Reproduction",
    "DEFAULTS",
    "OPTION_HELP",
    "METAVARS",
    "SEED_CLAIMS",
    "check_config",
]

_LAZY = {"reproduce": ".run", "run_reproduction": ".run", "Reproduction": ".result"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
