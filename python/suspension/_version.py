"""The package version, in the lowest layer: the subpackages read it here, never from the package root.

The root (``suspension/__init__.py``) re-exports it; ``pyproject.toml`` holds the same string
(``tests/test_layout.py`` checks that the two agree).
"""

from __future__ import annotations

__all__ = ["__version__"]

__version__ = "0.1.0"
