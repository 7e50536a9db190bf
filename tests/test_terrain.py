"""Material presets under a Daisy foot: rigid ones barely sink, soft ones sink to their
calibrated depth, a buried plate stops the foot (issue: foundation, terrain scenarios)."""

import pytest

from tercap_drake.sinkage import TRIPOD_LOAD_N, foot_sinkage, static_stiffness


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
    assert depth <= plate.sinkage_m < depth + 0.002
