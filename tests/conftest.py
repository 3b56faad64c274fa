"""Shared test settings.

Under CI (the ``CI`` environment variable set) hypothesis runs derandomised,
so a submission's result does not depend on the draw; locally it explores
new cases each run (and keeps failures in its example database).
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
