"""Random drivelines through every method of the general core (a script, not a test module).

    python3 tests/fuzz_drivelines.py SEED COUNT [MODEL [HYSTERESIS]]

MODEL: "karnopp" (default), "stick-slip" or "mixed"; HYSTERESIS: the probability of a washer
per compliance (default 0). Each of COUNT drivelines of tests/_random_drivelines.py runs to
2 s at rtol 1e-8 with auto, Verner and BDF; printed: the flags per method, the failures with
their messages, and the drivelines where auto's speeds differ from Verner's by more than 1e-4
or from BDF's by more than 1e-3 of the speed scale (a lost event shows there). Issue 12's
note lists what seeds 0-2 and 11-13 gave.
"""

from __future__ import annotations

import collections
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _random_drivelines import random_driveline  # noqa: E402

from clutchjudder import _core  # noqa: E402

METHODS = {2: "auto", 1: "erk", 0: "bdf"}


def main(argv: list[str]) -> int:
    seed = int(argv[1]) if len(argv) > 1 else 0
    count = int(argv[2]) if len(argv) > 2 else 100
    model = argv[3] if len(argv) > 3 else "karnopp"
    hysteresis = float(argv[4]) if len(argv) > 4 else 0.0
    rng = np.random.default_rng(seed)
    flags: collections.Counter = collections.Counter()
    bad: list[tuple] = []
    start = time.time()
    t = np.linspace(0.0, 2.0, 401)
    for i in range(count):
        spec = random_driveline(rng, model=model, hysteresis=hysteresis)
        m = _core.DrivelineModel(spec)
        runs = {}
        for method in METHODS:
            r = _core.run_driveline(m, m.initial_state(), t, 1e-8, 1e-10, 10**6, 10**5, 0.0,
                                    method=method)
            flags[(METHODS[method], r["flag_name"])] += 1
            runs[method] = r
            if r["flag"] != 0:
                bad.append((i, METHODS[method], r["flag_name"], r["message"][:150]))
        if all(r["flag"] == 0 for r in runs.values()):
            n = m.n_bodies
            auto, erk, bdf = (runs[k]["output"][:, 1:1 + n] for k in (2, 1, 0))
            scale = np.abs(auto).max() + 1.0
            d_erk, d_bdf = np.abs(auto - erk).max() / scale, np.abs(auto - bdf).max() / scale
            if d_erk > 1e-4 or d_bdf > 1e-3:
                bad.append((i, "disagree", f"auto-erk {d_erk:.2e}", f"auto-bdf {d_bdf:.2e}"))
    print(dict(flags), f"{time.time() - start:.1f} s")
    for b in bad:
        print(b)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
