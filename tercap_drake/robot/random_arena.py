"""Random majority-mattress arenas for planner studies.

Stage: world description (thesis 6.3 experiment 2 and 7.3: a mattress arena with a few planks
and plates hidden under the mattress). :func:`random_scenario` draws one from a seed: the
thesis' 4.6 m x 4.6 m arena of mattress, 1-3 planks (rigid, visible) and 2-4 buried plates
(square, 0.2-0.45 m, under the mattress, not touching a plank or each other), the start pose
in the corner of ``tercap_drake.robot.scenario.DEFAULT_SCENARIO``. Every arena passes
``scenario.validate_scenario``.
"""

import numpy as np

from tercap_drake.robot import scenario as scn

ARENA = 4.6
EDGE = 0.3        # objects keep this far from the arena's edges [m]
GAP = 0.15        # and this far from each other [m]


def _overlaps(a, b, gap: float) -> bool:
    (ax, ay, aw, ah), (bx, by, bw, bh) = a, b
    return abs(ax - bx) < (aw + bw) / 2 + gap and abs(ay - by) < (ah + bh) / 2 + gap


def random_scenario(seed: int, planks=(1, 3), plates=(2, 4)) -> scn.Scenario:
    """A random majority-mattress arena (same seed, same arena)."""
    rng = np.random.default_rng([20261214, int(seed)])
    boxes, patches, buried = [], [], []
    start = (0.6, 0.6)
    keep_clear = (start[0], start[1], 0.5, 0.5)  # the robot starts on mattress

    def place(w, h, tries=200):
        for _ in range(tries):
            c = (rng.uniform(EDGE + w / 2, ARENA - EDGE - w / 2), rng.uniform(EDGE + h / 2, ARENA - EDGE - h / 2))
            box = (c[0], c[1], w, h)
            if not any(_overlaps(box, b, GAP) for b in boxes + [keep_clear]):
                boxes.append(box)
                return c
        return None

    for _ in range(int(rng.integers(planks[0], planks[1] + 1))):
        w, h = rng.uniform(0.25, 0.35), rng.uniform(0.8, 1.4)
        if rng.random() < 0.5:
            w, h = h, w
        c = place(w, h)
        if c is not None:
            patches.append(scn.Patch(material="plank", center=[float(c[0]), float(c[1])], size=[float(w), float(h)]))
    for _ in range(int(rng.integers(plates[0], plates[1] + 1))):
        s = float(rng.uniform(0.2, 0.45))
        c = place(s, s)
        if c is not None:
            buried.append(scn.Buried(material="plate", center=[float(c[0]), float(c[1])], size=[s, s], depth=0.03))
    sc = scn.Scenario(name=f"random_{seed}", description=f"random majority-mattress arena, seed {seed}",
                      arena=scn.Arena(size=[ARENA, ARENA], resolution=0.05), default_material="mattress",
                      patches=patches, buried=buried, start=scn.Start(xy=list(start), yaw=0.0))
    scn.validate_scenario(sc, label=sc.name)
    return sc
