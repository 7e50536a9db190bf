"""Soft-ground contact meshes of the foot and shank (tercap_drake.robot.foot_mesh), checked as meshes
and against Drake's contact with the model's fine sphere."""

import collections

import numpy as np
import pytest

from tercap_drake.robot import daisy as d
from tercap_drake.robot import daisy_model
from tercap_drake.robot import foot_mesh as fm
from tercap_drake.robot.sinkage import foot_sinkage, static_stiffness


def _edges_shared_twice(F) -> bool:
    count = collections.Counter()
    for f in F:
        for i in range(3):
            count[tuple(sorted((f[i], f[(i + 1) % 3])))] += 1
    return set(count.values()) == {2}


@pytest.mark.parametrize("faces", [20, 8])
@pytest.mark.parametrize("down", [(0, 0, -1.0), (0.855, 0.497, -0.011), (-0.2, 0.9, -0.4)])
def test_foot_mesh_is_closed_with_the_spheres_volume_and_a_face_down(down, faces):
    V, F = fm.foot_mesh(d.FOOT_RADIUS, down, faces)
    assert len(F) == faces and _edges_shared_twice(F)
    assert fm.mesh_volume(V, F) == pytest.approx(4 / 3 * np.pi * d.FOOT_RADIUS ** 3, rel=1e-12)
    u = np.asarray(down) / np.linalg.norm(down)
    normals = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert np.max(normals @ u) == pytest.approx(1.0, abs=1e-12)   # a face looks down
    # the bottom face sits at the inradius of the volume-matched polyhedron: 0.939 r for the
    # icosahedron (1.5 mm above the sphere's bottom), (pi / 3^1.5)^(1/3) = 0.845 r for the octahedron
    inradius = 0.939 if faces == 20 else (np.pi / 3 ** 1.5) ** (1 / 3)
    assert fm.support_height(V, u) == pytest.approx(inradius * d.FOOT_RADIUS, rel=2e-3)


def test_mesh_sizes_out_of_range_are_refused():
    with pytest.raises(ValueError, match="12 faces"):
        fm.foot_mesh(d.FOOT_RADIUS, (0, 0, -1.0), 12)
    with pytest.raises(ValueError, match="at least 3 sides"):
        fm.shank_mesh(daisy_model.SHANK_RADIUS, daisy_model.SHANK_LENGTH, 2)


@pytest.mark.parametrize("sides", [6, 4, 3])
def test_shank_mesh_is_a_closed_prism_with_the_cylinders_volume(sides):
    V, F = fm.shank_mesh(daisy_model.SHANK_RADIUS, daisy_model.SHANK_LENGTH, sides)
    assert len(V) == 2 * sides
    assert _edges_shared_twice(F)
    assert fm.mesh_volume(V, F) == pytest.approx(np.pi * daisy_model.SHANK_RADIUS ** 2 * daisy_model.SHANK_LENGTH,
                                                 rel=1e-12)
    np.testing.assert_allclose(V[:, 2].min(), -0.5 * daisy_model.SHANK_LENGTH)


@pytest.mark.parametrize("faces, sides", [(20, 4), (20, 6), (8, 4)])
@pytest.mark.parametrize("material", ["mattress", "foam"])
def test_meshes_sink_into_soft_ground_as_the_fine_sphere_does(material, faces, sides):
    """Drake's hydroelastic contact: the icosahedron (or octahedron) + prism against the sphere +
    cylinder at the previous 5 mm tessellation, statically under the tripod load and as a
    load-sweep slope."""
    coarse = dict(foot_geometry="mesh", soft_foot_faces=faces, shank_sides=sides)
    mesh = foot_sinkage(material, **coarse).sinkage_m
    fine = foot_sinkage(material, foot_geometry="primitive", resolution_hint=0.005).sinkage_m
    assert mesh == pytest.approx(fine, rel=0.02)
    if material == "mattress":
        k_mesh = static_stiffness(material, **coarse)
        k_fine = static_stiffness(material, foot_geometry="primitive", resolution_hint=0.005)
        # (the octahedron's flat bottom changes how the cross-section grows with depth: its
        # slope reads 4 % low, inside issue 18's 5 % criterion; the icosahedron's within 2 %)
        assert k_mesh == pytest.approx(k_fine, rel=0.02 if faces == 20 else 0.05)


@pytest.mark.parametrize("material", ["floor", "plank"])
def test_rigid_ground_meets_the_model_sphere_only(material):
    """On rigid materials the foot is the fine sphere (collision filters), so it sinks exactly as
    before; and over a buried plate the sphere stops on the plate."""
    mesh = foot_sinkage(material, foot_geometry="mesh").sinkage_m
    fine = foot_sinkage(material, foot_geometry="primitive", resolution_hint=0.005).sinkage_m
    assert mesh == pytest.approx(fine, abs=1e-6)


def test_a_plate_under_the_mattress_stops_the_mesh_foot():
    # Without the cover the foot stops on the plate itself; with it (the default), in the 2 cm
    # layer over the plate (docs/terrain-physics.md): the coarse mesh within 0.3 mm of the fine
    # sphere either way (measured 13.35 mm against 13.59 mm with the cover).
    mesh = foot_sinkage("mattress", foot_geometry="mesh", buried_depth=0.02, buried_cover=False).sinkage_m
    fine = foot_sinkage("mattress", foot_geometry="primitive", buried_depth=0.02, buried_cover=False).sinkage_m
    assert mesh == pytest.approx(fine, abs=2e-4)
    mesh = foot_sinkage("mattress", foot_geometry="mesh", buried_depth=0.02).sinkage_m
    fine = foot_sinkage("mattress", foot_geometry="primitive", buried_depth=0.02).sinkage_m
    assert mesh == pytest.approx(fine, abs=3e-4) and mesh < 0.016


def test_simulated_daisy_has_soft_feet_filtered_by_material():
    """The robot block adds one icosahedron per foot, which Drake's proximity engine pairs with
    the soft terrain only, while the sphere pairs with everything else."""
    from pydrake.geometry import Role

    from tercap_drake.robot import scenario as scn
    from tercap_drake.robot import sim_robot, terrain
    sc = scn.load_scenario("mixed_terrain")
    diagram, h = sim_robot.build_simulated_daisy(sc, sim_robot.SimConfig())
    assert len(h.soft_foot_geometries) == d.NUM_LEGS
    assert set(h.leg_of_geometry) >= set(h.soft_foot_geometries)
    ctx = diagram.CreateDefaultContext()
    sg_ctx = h.scene_graph.GetMyContextFromRoot(ctx)
    inspector = h.scene_graph.get_query_output_port().Eval(sg_ctx).inspector()
    soft = set(terrain.soft_terrain_geometries(h.terrain))
    rigid = set(h.terrain.boxes) - soft
    assert soft and rigid
    for foot, soft_foot in zip(h.foot_geometries, h.soft_foot_geometries):
        assert inspector.GetShape(soft_foot).__class__.__name__ == "Mesh"
        assert all(inspector.CollisionFiltered(foot, g) for g in soft)
        assert not any(inspector.CollisionFiltered(foot, g) for g in rigid)
        assert not any(inspector.CollisionFiltered(soft_foot, g) for g in soft)
        assert all(inspector.CollisionFiltered(soft_foot, g) for g in rigid | set(h.chassis_geometries))
    assert all(inspector.GetProximityProperties(g) is not None
               for g in inspector.GetAllGeometryIds(Role.kProximity))


def test_no_foot_is_in_contact_with_its_own_shank():
    """The tibia's foot sphere, shank and meshes overlap by design; SceneGraph does not filter
    geometries of one body by itself (each foot reported ~12 kN against its own shank)."""
    import numpy as np
    from pydrake.systems.analysis import Simulator

    from tercap_drake.robot import daisy, sim_robot
    from tercap_drake.robot import scenario as scn
    sc, cfg = scn.load_scenario("majority_mattress"), sim_robot.SimConfig()
    diagram, h = sim_robot.build_simulated_daisy(sc, cfg)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    sim_robot.set_initial_state(h, ctx, sc, cfg)
    diagram.GetInputPort("desired_state").FixValue(ctx, np.concatenate([daisy.nominal_joint_positions(), np.zeros(18)]))
    diagram.GetInputPort("tau_feedforward").FixValue(ctx, np.zeros(18))
    sim.AdvanceTo(0.2)
    cr = diagram.GetOutputPort("contact_results").Eval(ctx)
    pairs = [cr.point_pair_contact_info(i) for i in range(cr.num_point_pair_contacts())]
    pairs += [cr.hydroelastic_contact_info(i) for i in range(cr.num_hydroelastic_contacts())]
    inspector = h.scene_graph.model_inspector()
    assert pairs, "the standing robot touches the ground"
    for info in pairs:
        ids = ((info.point_pair().id_A, info.point_pair().id_B) if hasattr(info, "point_pair")
               else (info.contact_surface().id_M(), info.contact_surface().id_N()))
        assert inspector.GetFrameId(ids[0]) != inspector.GetFrameId(ids[1]), [inspector.GetName(g) for g in ids]
