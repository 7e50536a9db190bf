"""Scenario schema, validation messages, tiling and ground truth."""

import numpy as np
import pytest

from tercap_drake.robot import scenario as scn
from tercap_drake.config import ConfigError

REQUIRED = ("flat_floor", "mattress", "mixed_terrain", "majority_mattress")

ISSUE_EXAMPLE = """
arena: {size: [4.6, 4.6], resolution: 0.05}
layer_thickness: 0.1
default_material: mattress
patches:
  - {material: plank, center: [1.0, 2.0], size: [0.3, 1.2]}
buried:
  - {material: plate, center: [3.2, 1.1], size: [0.4, 0.4], depth: 0.03}
start: {xy: [0.5, 0.5], yaw: 0.0}
materials:
  mattress: {hydroelastic_modulus: 3.0e4, dissipation: 5.0, friction: 0.8}
"""


def test_builtin_scenarios_load():
    names = scn.available_scenarios()
    for n in REQUIRED:
        assert n in names
        sc = scn.load_scenario(n)
        gt = scn.ground_truth(sc)
        assert gt.grid.shape == (96, 96)


def test_issue_schema_example_is_accepted_and_overrides_merge():
    sc = scn.parse_scenario(ISSUE_EXAMPLE)
    table = scn.resolve_materials(sc)
    presets = scn.load_material_presets()
    assert table["mattress"].hydroelastic_modulus == 3.0e4
    assert table["mattress"].point_stiffness == presets["mattress"].point_stiffness  # kept from preset
    assert set(presets) >= {"floor", "plank", "plate", "foam", "mattress"}


@pytest.mark.parametrize("text,needle", [
    ("arena: {sise: [4.6, 4.6]}", "arena.sise: unknown key"),
    ("patches: [{material: mattres, center: [1, 1], size: [1, 1]}]", "unknown material 'mattres'"),
    ("patches: [{material: plank, center: [4.5, 1], size: [1, 1]}]", "outside the 4.6 x 4.6 m arena"),
    ("patches: [{material: plank, center: [1, 1], size: [-1, 1]}]", "patches[0].size: sizes must be positive"),
    ("layer_thickness: thick", "layer_thickness: expected a number"),
    ("buried: [{center: [1, 1], size: [0.2, 0.2], depth: 0.3}]", "buried[0].depth"),
    ("default_material: lava", "default_material: unknown material 'lava'"),
    ("start: {xy: [9, 9]}", "start.xy"),
    # issue 22: values that passed and then crashed, or were silently ignored
    ("arena: {resolution: .nan}", "arena.resolution: must be a finite number"),
    ("arena: {resolution: .inf}", "arena.resolution: must be a finite number"),
    ("arena: {margin: .nan}", "arena.margin: must be a finite number"),
    ("arena: {size: [.inf, 4.6]}", "arena.size[0]: must be a finite number"),
    ("floor_margin: .nan", "floor_margin: must be a finite number"),
    ("floor_margin: 1e300", "floor_margin: must be in 0 .. 100 m"),
    ("patches: [{material: plank, center: [.nan, 1], size: [1, 1]}]", "patches[0].center[0]: must be a finite"),
    ("arena: {size: [300, 300]}", "more than 250000 cells"),
    ("arena: {size: [100000, 100000], resolution: 10}", "more than 250000 cells"),
    ("materials: {mattress: {hydroelastic_modulus: -5.0}}", "materials.mattress.hydroelastic_modulus: must be finite and positive"),
    ("materials: {mattress: {hydroelastic_modulus: .nan}}", "materials.mattress.hydroelastic_modulus"),
    ("materials: {foam: {friction: -0.2}}", "materials.foam.friction: must be finite and non-negative"),
    ("materials: {foam: {color: [0.5, 0.5]}}", "materials.foam.color: expected [r, g, b, a]"),
    ("materials: {goo: {point_stiffness: 0.0}}", "materials.goo.point_stiffness"),
])
def test_bad_scenarios_give_one_clear_line(text, needle):
    with pytest.raises(ConfigError) as e:
        scn.parse_scenario(text, label="bad.yaml")
    msg = str(e.value)
    assert needle in msg and msg.startswith("bad.yaml: ") and "\n" not in msg


def test_missing_scenario_lists_builtins():
    with pytest.raises(ConfigError, match="built-in: .*majority_mattress"):
        scn.load_scenario("no_such_scenario")


def test_surface_boxes_tile_the_arena_without_overlap():
    sc = scn.load_scenario("mixed_terrain")
    W, H = sc.arena.size
    inner = [b for b in scn.surface_boxes(sc) if b.x0 >= 0 and b.x1 <= W and b.y0 >= 0 and b.y1 <= H]
    area = sum((b.x1 - b.x0) * (b.y1 - b.y0) for b in inner)
    assert abs(area - W * H) < 1e-9
    rng = np.random.default_rng(0)
    for x, y in rng.uniform(0, W, (400, 2)):
        covering = [b for b in inner if b.x0 < x < b.x1 and b.y0 < y < b.y1]
        assert len(covering) == 1
        assert covering[0].material == scn.material_at(sc, x, y)


def test_later_patches_win_and_ground_truth_marks_buried_objects():
    sc = scn.parse_scenario("""
default_material: mattress
patches:
  - {material: plank, center: [1.0, 1.0], size: [1.0, 1.0]}
  - {material: foam, center: [1.0, 1.0], size: [0.2, 0.2]}
buried:
  - {material: plate, center: [3.0, 3.0], size: [0.4, 0.4], depth: 0.02}
""")
    assert scn.material_at(sc, 1.0, 1.0) == "foam"
    assert scn.material_at(sc, 1.3, 1.0) == "plank"
    gt = scn.ground_truth(sc)
    r, c = gt.grid.index_of((3.0, 3.0))
    assert gt.buried_id[r, c] == 0 and gt.stiff[r, c] and gt.rho[r, c] == 0.0
    r, c = gt.grid.index_of((2.0, 2.0))
    assert not gt.stiff[r, c] and gt.material[r, c] == "mattress"
    assert gt.stiff.sum() > 0


def test_a_foot_disk_over_a_plank_edge_is_on_a_border():
    sc = scn.load_scenario("mixed_terrain")   # plank centred (3.5, 1.0), 1.2 m x 0.3 m
    r = 0.025
    assert not scn.truth_on_border(sc, 3.5, 1.0, r)              # plank middle
    assert not scn.truth_on_border(sc, 3.5, 1.15 + 1.01 * r, r)  # mattress just clear of it
    assert scn.truth_on_border(sc, 3.5, 1.15 + 0.5 * r, r)       # centre on mattress, disk on plank
    assert scn.truth_on_border(sc, 3.5, 1.15 - 0.5 * r, r)
    assert scn.truth_at(sc, 3.5, 1.15 + 0.5 * r)[1] is False


def test_a_binary_or_non_utf8_scenario_file_is_one_line(tmp_path):
    for name, data in (("bin.yaml", b"arena:\x00\x01\x02"), ("latin1.yaml", "name: caf\xe9\n".encode("latin-1"))):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ConfigError) as e:
            scn.load_scenario(tmp_path / name)
        assert str(e.value).startswith(str(tmp_path / name)) and "\n" not in str(e.value)


def test_the_cell_bound_admits_a_25_m_arena():
    scn.parse_scenario("arena: {size: [24.8, 24.8]}")  # 500 x 500 cells with the 0.1 m margins
