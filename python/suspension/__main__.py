"""``python -m suspension``: the console script."""

import sys

from .cli import main

sys.exit(main())
