"""Re-slip counts agree between the integration methods on randomised engagements (issue 10).

The count (metrics.py: slip intervals after lock-up of at least RESLIP_MIN_DURATION_S) must not
depend on the method: grazing exits from the Karnopp band, which some methods locate and others
do not, last far less than the minimum.
"""

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder.metrics import RESLIP_MIN_DURATION_S

BODIES = ("flywheel", "disc", "hub", "gearbox", "differential", "wheels", "vehicle")
SHAFTS = ("input_shaft", "propeller_shaft", "half_shafts", "tyres")
LININGS = ("A", "B", "C", "D")


def randomised(n, seed=2):
    """n engagements: +-50 % on the inertias, stiffnesses, clamp load and release time, t_end 9 s,
    the paper linings in turn."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        base = cj.paper_parameters(LININGS[i % 4])
        kw = {f"inertias.{b}": getattr(base.inertias, b) * rng.uniform(0.5, 1.5) for b in BODIES}
        kw.update({f"compliances.{s}.stiffness": getattr(base.compliances, s).stiffness
                   * rng.uniform(0.5, 1.5) for s in SHAFTS})
        kw["clutch.max_clamp_load"] = base.clutch.max_clamp_load * rng.uniform(0.5, 1.5)
        kw["engagement.release_time"] = base.engagement.release_time * rng.uniform(0.5, 1.5)
        kw["solver.t_end"] = 9.0
        out.append(base.replace(**kw))
    return out


# The first 24 of seed 2 and six later ones on which counting every exit from the band gave
# different counts: 29 and 47 between imex at rtol 1e-10, erk at 1e-10 and 1e-8, bdf at 1e-9;
# 118-161 between the default method and erk at 1e-10 (of 240 samples: 7 of them so).
CHOSEN = (*range(24), 29, 47, 118, 141, 146, 161)

# Each method where its trajectory is accurate enough for the slip at the band's scale
# (0.1 rad/s): at rtol 1e-6 imex, erk and bdf are off by up to 0.26, 0.05 and 0.44 rad/s after
# lock-up on these engagements (the default method 2e-3), and erk by 0.1 ms in the timing of a
# 1 ms re-slip; at rtol 1e-8 imex and erk agreed with erk at 1e-10 on all 240, bdf on 236.
METHODS = {"auto": {}, "imex": {"solver.rtol": 1e-8}, "erk": {"solver.rtol": 1e-8},
           "bdf": {"solver.rtol": 1e-9, "solver.atol": 1e-11}}


def _slip_intervals(r):
    """(start, end) of each interval out of the band after lock-up, from the events."""
    out, start = [], None
    for e in r.events:
        if e.t <= r.lockup_time:
            continue
        if e.kind == "slip" and start is None:
            start = e.t
        elif e.kind == "lock_up" and start is not None:
            out.append((start, e.t))
            start = None
    if start is not None:
        out.append((start, r.t[-1]))
    return out


@pytest.fixture(scope="module")
def runs():
    samples = randomised(max(CHOSEN) + 1)
    return {i: {m: cj.simulate(samples[i].replace(**{"solver.method": m, **kw}))
                for m, kw in METHODS.items()} for i in CHOSEN}


def test_reslip_counts_agree_between_methods(runs):
    counts = {i: {m: r.metrics["reslips"] for m, r in by.items()} for i, by in runs.items()}
    differing = {i: c for i, c in counts.items() if len(set(c.values())) > 1}
    assert not differing
    assert sum(c["auto"] > 0 for c in counts.values()) >= 15  # most of them re-slip


def test_the_samples_graze_the_band(runs):
    # what made the methods differ: exits that return within a fraction of the minimum, and
    # counts of every exit that differ between the methods
    short = [b - a for by in runs.values() for r in by.values() for a, b in _slip_intervals(r)
             if b - a < 0.25 * RESLIP_MIN_DURATION_S]
    assert len(short) >= 5
    every_exit = {i: {len(_slip_intervals(r)) for r in by.values()} for i, by in runs.items()}
    assert sum(len(v) > 1 for v in every_exit.values()) >= 1


@pytest.mark.parametrize("index", [0, 3, 6, 9])
def test_reslip_counts_agree_with_exact_stick_slip(index):
    # stuck/slip events in place of the band: the same definition, the same agreement
    p = randomised(index + 1, seed=5)[index].replace(**{"clutch.friction_model": "stick-slip"})
    counts = {m: cj.simulate(p.replace(**{"solver.method": m, **kw})).metrics["reslips"]
              for m, kw in METHODS.items() if m != "bdf"}
    assert len(set(counts.values())) == 1 and counts["auto"] > 0, counts


@pytest.mark.parametrize("friction_model", ["karnopp", "stick-slip"])
@pytest.mark.parametrize("lining", cj.PAPER_LININGS)
def test_paper_reslip_counts_agree_between_methods(lining, friction_model):
    # the paper engagements to 9 s (tests/test_metrics.py pins the counts to a dense trajectory)
    p = cj.paper_parameters(lining).replace(**{"solver.t_end": 9.0,
                                               "clutch.friction_model": friction_model})
    counts = {m: cj.simulate(p.replace(**{"solver.method": m, **kw})).metrics["reslips"]
              for m, kw in METHODS.items()}
    assert len(set(counts.values())) == 1, counts
