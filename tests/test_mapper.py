"""GpStiffnessMapper / StiffnessMapVisualizer systems and the map files (mapper.py, map_io.py)."""

import base64
import math
import re

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from tercap_drake.mapping.gp_map import GpMapConfig, Observation, StiffnessGpMap
from tercap_drake.mapping.map_io import plot_map_png, read_map_npz, write_map_npz
from tercap_drake.mapping.mapper import GpStiffnessMapper, StiffnessMapVisualizer, draw_stiffness_map, prior_map
from tercap_drake.messages import FootholdMeasurement
from tercap_drake.robot.scenario import ground_truth, load_scenario, map_grid


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("majority_mattress")


@pytest.fixture(scope="module")
def grid(scenario):
    return map_grid(scenario)


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost"))


def measurement(id, leg, x, y, rho, time=0.0, accepted=True):
    return FootholdMeasurement(id=id, time=time, leg=leg, sequence=id, x=x, y=y, K=1e4, rse=1.0,
                               mse=1.0, rho=rho, rigid=rho == 0.0, accepted=accepted,
                               reject_reason="" if accepted else "rse")


def outbox(rng, n, start=1):
    return tuple(measurement(i, i % 6, *rng.uniform(0.2, 4.4, 2), float(rng.uniform()),
                             time=0.001 * i) for i in range(start, start + n))


def test_mapper_steps_and_matches_core(grid):
    rng = np.random.default_rng(0)
    cfg = GpMapConfig()
    mapper = GpStiffnessMapper(cfg, grid)
    ctx = mapper.CreateDefaultContext()
    m0 = mapper.GetOutputPort("stiffness_map").Eval(ctx)
    assert m0.n_obs == 0 and m0.version == 0 and np.all(m0.mean == 1.0) and m0.leg_mean.shape == (6,) + grid.shape
    box = outbox(rng, 9)
    box += (measurement(10, 2, 1.0, 1.0, math.nan, 0.01),             # accepted but no score
            measurement(11, 3, 2.0, 2.0, 0.5, 0.011, accepted=False))  # rejected
    port = mapper.GetInputPort("foothold_measurements")
    port.FixValue(ctx, box)
    sim = Simulator(mapper, ctx)
    sim.AdvanceTo(0.002)  # events at t = 0 and 0.004 s: one tick
    out = mapper.GetOutputPort("stiffness_map").Eval(ctx)
    assert out.n_obs == 9 and out.version == 1
    ref = StiffnessGpMap(cfg, grid)
    for m in box:
        ref.push_measurement(m)
    ref.process()
    mean, std, leg_mean, leg_std = ref.layers()
    np.testing.assert_allclose(out.mean, mean, atol=1e-12)
    np.testing.assert_allclose(out.std, std, atol=1e-12)
    np.testing.assert_allclose(out.leg_mean, leg_mean, atol=1e-12)
    np.testing.assert_allclose(out.x, grid.x)
    # the same outbox again: nothing new, no new version
    sim.AdvanceTo(0.05)
    assert mapper.GetOutputPort("stiffness_map").Eval(ctx).version == 1
    # the outbox moves on; ids <= 11 are not handled again
    port.FixValue(ctx, box[5:] + outbox(rng, 3, start=12))
    sim.AdvanceTo(0.06)
    out = mapper.GetOutputPort("stiffness_map").Eval(ctx)
    assert out.n_obs == 12 and out.version == 2
    assert mapper.gp_map(ctx).n_obs == 12


def test_update_is_idempotent_and_contexts_are_independent(grid):
    rng = np.random.default_rng(1)
    mapper = GpStiffnessMapper(GpMapConfig(per_leg=False), grid)
    a, b = mapper.CreateDefaultContext(), mapper.CreateDefaultContext()
    mapper.GetInputPort("foothold_measurements").FixValue(a, outbox(rng, 4))
    mapper.GetInputPort("foothold_measurements").FixValue(b, outbox(rng, 2))
    for ctx in (a, b):
        state = ctx.Clone().get_mutable_state()
        mapper.CalcForcedUnrestrictedUpdate(ctx, state)
        mapper.CalcForcedUnrestrictedUpdate(ctx, state)  # evaluated twice before applying
        ctx.SetAbstractState(0, state.get_abstract_state(0).get_value())
    mapper.ExecuteForcedEvents(a)  # and once more through the forced-event path: nothing new
    mapper.GetInputPort("foothold_measurements").FixValue(a, outbox(rng, 3, start=5))
    state = a.Clone().get_mutable_state()
    mapper.CalcForcedUnrestrictedUpdate(a, state)
    mapper.CalcForcedUnrestrictedUpdate(a, state)  # the GP exists now: the holder's last id guards
    a.SetAbstractState(0, state.get_abstract_state(0).get_value())
    assert mapper.GetOutputPort("stiffness_map").Eval(a).n_obs == 7
    mapper.GetInputPort("foothold_measurements").FixValue(a, outbox(rng, 4))
    out_a = mapper.GetOutputPort("stiffness_map").Eval(a)
    out_b = mapper.GetOutputPort("stiffness_map").Eval(b)
    assert out_a.n_obs == 7 and out_b.n_obs == 2
    assert out_a.leg_mean.shape[0] == 0
    assert mapper.gp_map(a) is not mapper.gp_map(b)
    fresh = mapper.CreateDefaultContext()
    assert mapper.gp_map(fresh) is None
    assert mapper.GetOutputPort("stiffness_map").Eval(fresh).n_obs == 0


def test_latency_delays_application(grid):
    mapper = GpStiffnessMapper(GpMapConfig(latency=0.02), grid)
    ctx = mapper.CreateDefaultContext()
    mapper.GetInputPort("foothold_measurements").FixValue(
        ctx, (measurement(1, 0, 1.0, 1.0, 0.2, time=0.0), measurement(2, 1, 1.5, 1.0, 0.3, time=0.015)))
    sim = Simulator(mapper, ctx)
    sim.AdvanceTo(0.01)
    assert mapper.GetOutputPort("stiffness_map").Eval(ctx).n_obs == 0
    sim.AdvanceTo(0.03)
    assert mapper.GetOutputPort("stiffness_map").Eval(ctx).n_obs == 1
    sim.AdvanceTo(0.05)
    assert mapper.GetOutputPort("stiffness_map").Eval(ctx).n_obs == 2


def _static_html_has(meshcat, text: str) -> bool:
    html = meshcat.StaticHtml()
    return any(text.encode() in base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", html))


def test_visualizer_redraws_only_on_new_versions(grid, meshcat):
    rng = np.random.default_rng(2)
    builder = DiagramBuilder()
    mapper = builder.AddSystem(GpStiffnessMapper(GpMapConfig(), grid))
    vis = builder.AddSystem(StiffnessMapVisualizer(meshcat, period=0.5, path="/test_map"))
    builder.Connect(mapper.GetOutputPort("stiffness_map"), vis.GetInputPort("stiffness_map"))
    builder.ExportInput(mapper.GetInputPort("foothold_measurements"), "foothold_measurements")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(ctx, outbox(rng, 6))
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(1.2)  # publishes at 0 (prior, version 0), 0.5 (version 1), 1.0 (unchanged)
    assert vis.draw_count == 2 and vis.drawn_version == 1
    assert _static_html_has(meshcat, "test_map/mean") and _static_html_has(meshcat, "test_map/std")


def test_a_recording_keys_the_map_as_it_grows_at_most_once_per_record_period(grid, meshcat):
    """Replays show the map growing (issue 23): a changed map is a new mesh keyed visible from its
    time, the one before hidden from then; changes within record_period wait; force keys the end."""
    import dataclasses
    vis = StiffnessMapVisualizer(meshcat, path="/rec_map", record_period=5.0)
    m0 = prior_map(GpMapConfig(), grid)
    meshcat.StartRecording(32.0, False)
    try:
        assert vis.record(m0, 0.0)
        assert not vis.record(m0, 6.0)                                   # the same version: nothing new
        m1, m2 = (dataclasses.replace(m0, version=v) for v in (1, 2))
        assert not vis.record(m1, 3.0)                                   # too soon after 0.0
        assert vis.record(m1, 5.0) and not vis.record(m2, 7.0) and vis.record(m2, 7.0, force=True)
    finally:
        meshcat.StopRecording()
    assert vis.recorded == [(0.0, 0), (5.0, 1), (7.0, 2)]
    assert all(_static_html_has(meshcat, f"rec_map/replay/v{k}/mean") for k in range(3))
    assert _static_html_has(meshcat, "rec_map/replay/v2/std") and not _static_html_has(meshcat, "rec_map/replay/v3")


def test_draw_stiffness_map_can_repeat(grid, meshcat):
    smap = prior_map(GpMapConfig(), grid)
    draw_stiffness_map(meshcat, smap, path="/again", show_std=False)
    draw_stiffness_map(meshcat, smap, path="/again", show_std=False)
    assert _static_html_has(meshcat, "again/mean") and not _static_html_has(meshcat, "again/std")


def test_map_npz_roundtrip_and_png(tmp_path, scenario, grid):
    rng = np.random.default_rng(3)
    mp = StiffnessGpMap(GpMapConfig(), grid)
    xy = rng.uniform(0.2, 4.4, (30, 2))
    for i, (x, y) in enumerate(xy):
        mp.push(Observation(0.01 * i, i % 6, x, y, float(i % 2)))
    mp.process()
    smap = mp.snapshot(time=1.0)
    path = write_map_npz(tmp_path / "out" / "map.npz", smap)
    back = read_map_npz(path)
    with np.load(path) as d:
        assert sorted(d.files) == sorted(["x", "y", "mean", "std", "leg_mean", "leg_std", "n_obs"])
    for k in ("x", "y", "mean", "std", "leg_mean", "leg_std"):
        np.testing.assert_array_equal(getattr(back, k), getattr(smap, k))
    assert back.n_obs == 30
    (tmp_path / "bad.npz").write_bytes(b"")
    np.savez(tmp_path / "bad.npz", x=np.zeros(2))
    with pytest.raises(ValueError, match="not a map file"):
        read_map_npz(tmp_path / "bad.npz")
    ff = {"x": xy[:, 0], "y": xy[:, 1], "rho": np.where(np.arange(30) % 5 == 0, np.nan, 0.5),
          "accepted": (np.arange(30) % 5 != 0).astype(float)}
    png = plot_map_png(tmp_path / "map.png", smap, truth_rho=ground_truth(scenario).rho, footfalls=ff,
                       walked=xy[:10])
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    png2 = plot_map_png(tmp_path / "map2.png", smap)  # no truth: two panels, narrower
    import struct
    w1, w2 = struct.unpack(">I", data[16:20])[0], struct.unpack(">I", png2.read_bytes()[16:20])[0]
    assert w2 < w1
