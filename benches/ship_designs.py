"""Regenerate the designs shipped with the package (python/suspension/data/designs/).

    python benches/ship_designs.py

One certified design per delay of the seed's spec (mass box +-195/+-25 kg,
zmax 0.08 m, umax 1500 m*sqrt(Pa), eps 1): the Wirtinger method at 1, 2, ...,
8 ms and the delay-free bounded real lemma at 0 ms. They are the defaults of
``suspension simulate`` and ``suspension montecarlo`` when no gain or design
is given (``suspension.synthesis.default_design``); tests/test_designs.py
re-verifies every file.
"""

from __future__ import annotations

import os
import sys

import suspension as s
from suspension.synthesis.shipped import DESIGN_DIR, shipped_name
from suspension.threads import blas_threads


def main() -> int:
    os.makedirs(DESIGN_DIR, exist_ok=True)
    with blas_threads(1):
        for ms in range(0, 9):
            delay = ms * 1e-3
            d = s.design_master(delay=delay, method="brl" if ms == 0 else "wirtinger")
            path = os.path.join(DESIGN_DIR, shipped_name(delay))
            d.save(path)
            v = d.verification
            print(
                f"{path}: {d.method} gamma {d.gamma:.5g}, swept {v.max_hinf:.4g}, margin {v.delay_margin * 1e3:.3g} ms"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
