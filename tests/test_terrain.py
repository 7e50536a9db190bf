"""Material presets under a Daisy foot: rigid ones barely sink, soft ones sink to their
calibrated depth, a buried plate stops the foot, and the layer has no cracks along tile lines
or at material edges (issue: foundation, terrain scenarios)."""

import pytest

from tercap_drake.robot.scenario import Patch
from tercap_drake.robot.sinkage import TRIPOD_LOAD_N, foot_sinkage, static_stiffness


@pytest.mark.parametrize("material", ["floor", "plank", "plate"])
def test_rigid_presets_sink_less_than_2mm(material):
    r = foot_sinkage(material, TRIPOD_LOAD_N)
    assert 0.0 < r.sinkage_m < 0.002


# Calibrated depths under the tripod-stance load (one third of 21 kg), the rig's own numbers
# with the default contact settings; the perceived stiffness of these presets is checked by the
# calibration tests (tests/test_calibration.py).
@pytest.mark.parametrize("material,depth", [("mattress", 0.040), ("foam", 0.050)])
def test_soft_presets_sink_to_their_calibrated_depth(material, depth):
    r = foot_sinkage(material, TRIPOD_LOAD_N)
    assert r.sinkage_m == pytest.approx(depth, rel=0.1)


def test_soft_presets_have_the_thesis_stiffness():
    mattress, foam = static_stiffness("mattress"), static_stiffness("foam")
    assert 2100.0 <= mattress <= 2600.0          # thesis Table 5 means 2075-2646 N/m
    assert foam < mattress                       # thesis Fig 22: foam ~1833 N/m
    assert foam == pytest.approx(1833.0, rel=0.25)


def test_soft_presets_carry_dynamic_peaks():
    # Walking loads a foot well past its share of the weight; the leg must not sink through.
    for material in ("mattress", "foam"):
        assert foot_sinkage(material, 2.5 * TRIPOD_LOAD_N).sinkage_m < 0.09


@pytest.mark.parametrize("depth", [0.01, 0.02])
def test_buried_plate_stops_the_foot_at_its_depth(depth):
    free = foot_sinkage("mattress", 2 * TRIPOD_LOAD_N)
    plate = foot_sinkage("mattress", 2 * TRIPOD_LOAD_N, buried_depth=depth)
    assert free.sinkage_m > depth + 0.01
    assert plate.sinkage_m < depth + 0.002
    # Without the cover the plate changes nothing until the foot reaches it.
    bare = foot_sinkage("mattress", 2 * TRIPOD_LOAD_N, buried_depth=depth, buried_cover=False)
    assert depth <= bare.sinkage_m < depth + 0.002


def _slope(**kw):
    """Perceived stiffness on the rig between a light load and the tripod load [N/m]."""
    lo, hi = foot_sinkage("mattress", 20.0, **kw), foot_sinkage("mattress", TRIPOD_LOAD_N, **kw)
    return (TRIPOD_LOAD_N - 20.0) / (hi.sinkage_m - lo.sinkage_m)


def test_the_soft_layer_over_a_plate_is_as_stiff_as_its_thickness():
    # The layer left over a plate 3 cm deep is a 3 cm layer: far stiffer than the 0.2 m one (a
    # sphere on an elastic foundation: K ~ sqrt(E / h), so about sqrt(0.1 / 0.015) ~ 2.6 x), felt
    # before the foot reaches the plate; a deeper plate is felt less; and the same plate under a
    # thinner layer of the same material gives the same reading (the layer above it is the same).
    free, d3, d5 = _slope(), _slope(buried_depth=0.03), _slope(buried_depth=0.05)
    assert d3 > 2.0 * free and free < d5 < d3
    assert foot_sinkage("mattress", TRIPOD_LOAD_N, buried_depth=0.03).sinkage_m < 0.025
    assert _slope(buried_depth=0.03, layer_thickness=0.1) == pytest.approx(d3, rel=0.05)
    # Without the cover a plate deeper than the foot sinks is not felt at all (the old model).
    assert _slope(buried_depth=0.05, buried_cover=False) == pytest.approx(free, rel=0.02)


def test_a_thinner_layer_is_stiffer():
    # Drake's compliant box: pressure gradient E / (t / 2). Half the layer, about sqrt(2) x the
    # perceived stiffness of a sphere foot (what the online stiffness scale follows).
    ratio = _slope(layer_thickness=0.1) / _slope()
    assert 1.2 < ratio < 1.7


# A patch elsewhere cuts the mattress into tiles along y = 0.9; the foot stands on that line.
_SEAM_PATCH = [Patch(material="plank", center=[0.95, 0.95], size=[0.1, 0.1])]


def test_a_tile_line_is_no_crack_in_the_mattress():
    plain = foot_sinkage("mattress").sinkage_m
    on_line = foot_sinkage("mattress", patches=_SEAM_PATCH, foot_xy=(0.4, 0.89)).sinkage_m
    assert on_line == pytest.approx(plain, rel=0.03)


def test_boxes_per_tile_do_crack_on_the_line():
    # The reason for the seamless volumes: one box per tile puts a zero-pressure face there.
    boxes = foot_sinkage("mattress", patches=_SEAM_PATCH, foot_xy=(0.4, 0.89), seamless=False).sinkage_m
    assert boxes > 1.3 * foot_sinkage("mattress").sinkage_m


@pytest.mark.parametrize("x", [0.44, 0.47])  # the ball (radius 0.025) ends 5 mm short of the plank
def test_mattress_beside_a_plank_is_as_soft_as_elsewhere(x):
    plank = [Patch(material="plank", center=[0.75, 0.5], size=[0.5, 1.0])]
    assert foot_sinkage("mattress", patches=plank, foot_xy=(x, 0.5)).sinkage_m == pytest.approx(
        foot_sinkage("mattress").sinkage_m, rel=0.03)


def test_plank_edge_is_hard():
    plank = [Patch(material="plank", center=[0.75, 0.5], size=[0.5, 1.0])]
    assert foot_sinkage("mattress", patches=plank, foot_xy=(0.5, 0.5)).sinkage_m < 0.003


# Foam as one rectangle (Drake's box) and as an L-shaped region (the lattice mesh).
@pytest.mark.parametrize("patches", [
    [Patch(material="foam", center=[0.75, 0.5], size=[0.5, 1.0])],
    [Patch(material="foam", center=[0.75, 0.5], size=[0.5, 1.0]),
     Patch(material="mattress", center=[0.9, 0.9], size=[0.2, 0.2])]])
def test_foam_mattress_edge_is_between_the_two(patches):
    lo, hi = foot_sinkage("mattress").sinkage_m, foot_sinkage("foam").sinkage_m
    for x in (0.47, 0.5, 0.53):
        s = foot_sinkage("mattress", patches=patches, foot_xy=(x, 0.5)).sinkage_m
        assert 0.95 * lo <= s <= 1.03 * hi


def test_volume_mesh_tetrahedra_have_positive_volume_and_cover_the_region():
    import numpy as np

    from tercap_drake.robot import scenario as scn
    from tercap_drake.robot.terrain import layer_volume_mesh
    sc = scn.load_scenario("majority_mattress")
    xs, ys, mats = scn.surface_tiling(sc)
    for name in ("mattress", "plank"):
        p, t = layer_volume_mesh(xs, ys, mats, name, sc.layer_thickness)
        a, b, c, d = (p[t[:, k]] for k in range(4))
        vol = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0
        assert np.all(vol > 0)
        area = sum((xs[i + 1] - xs[i]) * (ys[j + 1] - ys[j]) for j, i in zip(*np.nonzero(mats == name)))
        assert vol.sum() == pytest.approx(area * sc.layer_thickness, rel=1e-9)
