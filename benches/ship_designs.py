"""Regenerate the designs shipped with the package (python/suspension/data/designs/).

    python benches/ship_designs.py            # the certified LMI designs, 0-8 ms (about 10 s)
    python benches/ship_designs.py --comfort  # the comfort design and its trade-off family (about 2 min)

The LMI designs: one certified design per delay of the seed's spec (mass box
+-195/+-25 kg, zmax 0.08 m, umax 1500 m*sqrt(Pa), eps 1): the Wirtinger method
at 1, 2, ..., 8 ms and the delay-free bounded real lemma at 0 ms. They are the
defaults of ``suspension simulate`` and ``suspension montecarlo`` when no gain
or design is given (``suspension.synthesis.default_design``).

The comfort design (``comfort-5ms.json``): ``suspension.tune`` with the default
goals and checks at 5 ms, certified by ``certify`` and verified; and the
trade-off family around it (``tradeoff-5ms.json``, ``suspension.tradeoff`` on
its defaults). ``suspension reproduce`` draws the family and runs every design
of it again in the nonlinear Monte Carlo. The tests re-verify
every file (tests/test_workflow.py).
"""

from __future__ import annotations

import argparse
import os
import sys

import suspension as s
from suspension.synthesis.shipped import COMFORT_DELAY, COMFORT_FILE, DESIGN_DIR, TRADEOFF_FILE, shipped_name
from suspension.threads import blas_threads
from suspension.tuning import save_tradeoff


def ship_lmi() -> None:
    for ms in range(0, 9):
        delay = ms * 1e-3
        d = s.design_master(delay=delay, method="brl" if ms == 0 else "wirtinger")
        path = os.path.join(DESIGN_DIR, shipped_name(delay))
        d.save(path)
        v = d.verification
        print(f"{path}: {d.method} gamma {d.gamma:.5g}, swept {v.max_hinf:.4g}, margin {v.delay_margin * 1e3:.3g} ms")


def ship_comfort() -> None:
    t = s.tradeoff(delay=COMFORT_DELAY, verbose=True)
    if t.comfort is None or t.comfort.design is None:
        raise SystemExit("the comfort design could not be tuned: nothing written")
    d = t.comfort.design
    d.save(COMFORT_FILE)
    save_tradeoff(t, TRADEOFF_FILE)
    v = d.verification
    print(f"{COMFORT_FILE}: gamma {d.gamma:.5g} (certified: {d.certificate}), swept {v.max_hinf:.4g}, K {d.K.round(4)}")
    print(f"{TRADEOFF_FILE}: {len(t.members)} members, {t.seconds:.1f} s")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--comfort", action="store_true", help="the comfort design and the trade-off family instead")
    args = p.parse_args()
    os.makedirs(DESIGN_DIR, exist_ok=True)
    with blas_threads(1):
        ship_comfort() if args.comfort else ship_lmi()
    return 0


if __name__ == "__main__":
    sys.exit(main())
