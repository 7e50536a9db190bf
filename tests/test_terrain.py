"""Material presets under a Daisy foot: rigid ones barely sink, soft ones sink to their
calibrated depth, a buried plate stops the foot (issue: foundation, terrain scenarios)."""

import pytest

from tercap_drake.sinkage import TRIPOD_LOAD_N, foot_sinkage, secant_stiffness


@pytest.mark.parametrize("material", ["floor", "plank", "plate"])
def test_rigid_presets_sink_less_than_2mm(material):
    r = foot_sinkage(material, TRIPOD_LOAD_N)
    assert 0.0 < r.sinkage_m < 0.002


# Calibrated depths under the tripod-stance load (one third of 21 kg), the rig's own numbers
# with the default contact settings; the perceived stiffness of these presets is checked by the
# calibration tests (tests/test_calibration.py).
@pytest.mark.parametrize("material,depth", [("mattress", 0.030), ("foam", 0.034)])
def test_soft_presets_sink_to_their_calibrated_depth(material, depth):
    r = foot_sinkage(material, TRIPOD_LOAD_N)
    assert r.sinkage_m == pytest.approx(depth, rel=0.1)


def test_soft_presets_are_ordered_like_the_thesis():
    # foam (~1.8 kN/m in the thesis) is softer than the mattress (~2.1-2.6 kN/m)
    assert secant_stiffness("foam") < secant_stiffness("mattress")


@pytest.mark.parametrize("depth", [0.01, 0.02])
def test_buried_plate_stops_the_foot_at_its_depth(depth):
    free = foot_sinkage("mattress", 2 * TRIPOD_LOAD_N)
    plate = foot_sinkage("mattress", 2 * TRIPOD_LOAD_N, buried_depth=depth)
    assert free.sinkage_m > depth + 0.01
    assert depth <= plate.sinkage_m < depth + 0.002
