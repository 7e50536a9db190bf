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


def _place(rng, W: float, H: float, w: float, h: float, avoid, tries: int):
    """A w x h box (centre x, centre y, w, h) drawn uniformly inside a W x H arena, EDGE from its
    sides and GAP from every box of ``avoid``; None after ``tries`` draws that all collide."""
    for _ in range(tries):
        box = (rng.uniform(EDGE + w / 2, W - EDGE - w / 2), rng.uniform(EDGE + h / 2, H - EDGE - h / 2), w, h)
        if not any(_overlaps(box, b, GAP) for b in avoid):
            return box
    return None


def _plank_size(rng, longest: float):
    """A plank's (w, h): 0.25-0.35 m wide, 0.8 m to ``longest`` long, along x or y at random."""
    w, h = rng.uniform(0.25, 0.35), rng.uniform(0.8, longest)
    return (h, w) if rng.random() < 0.5 else (w, h)


def random_scenario(seed: int, planks=(1, 3), plates=(2, 4)) -> scn.Scenario:
    """A random majority-mattress arena (same seed, same arena)."""
    rng = np.random.default_rng([20261214, int(seed)])
    boxes, patches, buried = [], [], []
    start = (0.6, 0.6)
    keep_clear = (start[0], start[1], 0.5, 0.5)  # the robot starts on mattress

    def place(w, h):
        box = _place(rng, ARENA, ARENA, w, h, boxes + [keep_clear], tries=200)
        if box is not None:
            boxes.append(box)
        return box

    for _ in range(int(rng.integers(planks[0], planks[1] + 1))):
        w, h = _plank_size(rng, 1.4)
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


# --------------------------------------------------------------------------- physics arenas

# Seeds of random_physics_scenario used while tuning (docs/unseen-terrain.md); every other seed
# is held out. The held-out table is the seeds HELD_OUT_SEEDS.
DEVELOPMENT_SEEDS = (1, 2, 3, 4)
HELD_OUT_SEEDS = tuple(range(101, 111))
SOFT = ("mattress", "foam")


def random_physics_scenario(seed: int, size=(3.0, 4.6), layer=(0.1, 0.3), planks=(0, 2), plates=(1, 3),
                            depth=(0.01, 0.03), minority=(0, 2)) -> scn.Scenario:
    """A random arena for the physics pipeline (same seed, same arena), for testing on terrain
    the pipeline was not tuned on (issue 20): a rectangle ``size`` m a side of one soft majority
    (mattress or foam) ``layer`` m thick, a few ``minority`` patches of the other soft material,
    ``planks`` rigid planks on the surface and ``plates`` steel plates (0.25-0.45 m square)
    ``depth`` m under the surface, away from the planks, each other and the start corner.
    Everything is drawn uniformly in the given ranges."""
    rng = np.random.default_rng([20261218, int(seed)])
    W, H = (float(round(rng.uniform(*size), 2)) for _ in range(2))
    t = float(round(rng.uniform(*layer), 3))
    majority = SOFT[int(rng.integers(2))]
    other = SOFT[1 - SOFT.index(majority)]
    start = (0.6, 0.6)
    keep_clear = (start[0], start[1], 0.6, 0.6)   # the robot starts on the majority
    boxes, patches, buried = [], [], []

    def place(w, h, avoid):
        return _place(rng, W, H, w, h, avoid + [keep_clear], tries=300)

    soft_patches = []
    for _ in range(int(rng.integers(minority[0], minority[1] + 1))):
        w, h = rng.uniform(0.6, 1.2), rng.uniform(0.6, 1.2)
        box = place(w, h, soft_patches)
        if box is not None:
            soft_patches.append(box)
            patches.append(scn.Patch(material=other, center=[float(box[0]), float(box[1])],
                                     size=[float(box[2]), float(box[3])]))
    n_planks = 0
    for _ in range(int(rng.integers(planks[0], planks[1] + 1))):
        box = place(*_plank_size(rng, min(1.4, 0.5 * min(W, H))), boxes)
        if box is not None:
            boxes.append(box)
            n_planks += 1
            patches.append(scn.Patch(material="plank", center=[float(box[0]), float(box[1])],
                                     size=[float(box[2]), float(box[3])]))
    for _ in range(int(rng.integers(plates[0], plates[1] + 1))):
        s = float(rng.uniform(0.25, 0.45))
        box = place(s, s, boxes)
        if box is not None:
            boxes.append(box)
            buried.append(scn.Buried(material="plate", center=[float(box[0]), float(box[1])], size=[s, s],
                                     depth=float(round(rng.uniform(*depth), 4))))
    sc = scn.Scenario(name=f"physics_{seed}",
                      description=(f"random physics arena, seed {seed}: {W} x {H} m of {majority} {t} m thick, "
                                   f"{len(soft_patches)} {other} patches, "
                                   f"{n_planks} planks, {len(buried)} plates "
                                   f"{', '.join(f'{b.depth * 100:.1f}' for b in buried)} cm deep"),
                      arena=scn.Arena(size=[W, H], resolution=0.05), layer_thickness=t, default_material=majority,
                      patches=patches, buried=buried, start=scn.Start(xy=list(start), yaw=0.0))
    scn.validate_scenario(sc, label=sc.name)
    return sc
