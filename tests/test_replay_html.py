"""replay.html opened as a reader would: in a headless browser (Chromium driven by playwright).

A short recorded walk on majority_mattress must give a page whose scene has the robot, the terrain,
the map (keyed versions that change over the replay, the live layer hidden), a footfall marker
per measured footfall (hidden before it was measured), the contact force arrows, the planned
path, the legend, a translucent map over the arena (the planks show through it, and are framed) and a camera that
sees both map panels whole. Skipped, saying why, where playwright or a
Chromium is missing (``pip install -e ".[browser]"`` and ``apt-get install chromium``, or
``python -m playwright install chromium``).
"""

import csv
import json
import shutil

import pytest

from tercap_drake.cli import main as tercap

playwright_api = pytest.importorskip(
    "playwright.sync_api", reason="playwright is not installed (pip install -e '.[browser]')")

CHROMIUM_ARGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]


def _launch(p):
    """Chromium from the system (apt) or playwright's own download; None if neither starts."""
    system = [exe for exe in (shutil.which("chromium"), shutil.which("chromium-browser")) if exe]
    for exe in (*system, None):  # None: playwright's own Chromium
        try:
            return p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS) if exe else \
                p.chromium.launch(args=CHROMIUM_ARGS)
        except Exception:  # noqa: BLE001 - not installed or cannot start here: try the next
            continue
    return None


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        b = _launch(p)
        if b is None:
            pytest.skip("no Chromium that playwright can start (apt-get install chromium, "
                        "or python -m playwright install chromium)")
        yield b
        b.close()


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "walk"
    assert tercap(["walk", "--scenario", "majority_mattress", "--path", "straight", "--length", "0.4",
                   "--duration", "6", "--replay", "replay.html", "--out", str(out), "-q"]) == 0
    with open(out / "footfalls.csv") as f:
        rows = list(csv.DictReader(f))
    return out / "replay.html", rows


SCENE = """() => {
  const node = (names) => { let n = viewer.scene_tree; for (const k of names) { n = n && n.children[k]; } return n; };
  const all = (n, path, out) => { out.push(path); for (const [k, c] of Object.entries(n.children)) all(c, path + '/' + k, out); return out; };
  const kids = (names) => { const n = node(names); return n ? Object.keys(n.children) : []; };
  const meshes = (n) => { let k = 0; if (n) n.object.traverse(o => { if (o.isMesh) k += 1; }); return k; };
  const vis = (names) => { const n = node(names); return n ? n.object.visible : null; };
  const cam = new viewer.camera.position.constructor(); viewer.camera.getWorldPosition(cam);
  const footfalls = kids(['footfalls']).flatMap(leg => kids(['footfalls', leg]).map(id => [leg, id]));
  return {
    robot: all(node(['drake', 'visualizer', 'daisy']) || {children: {}}, '', []).filter(p => p.includes('chassis')).length,
    terrain: kids(['drake', 'visualizer']).filter(k => k.startsWith('terrain_') || k.startsWith('buried_')).length,
    versions: kids(['stiffness_map', 'replay']).map(v => [v, vis(['stiffness_map', 'replay', v]),
               meshes(node(['stiffness_map', 'replay', v, 'mean']))]),
    live_map: vis(['stiffness_map', 'mean']),
    live_map_meshes: meshes(node(['stiffness_map', 'mean'])) + meshes(node(['stiffness_map', 'std'])),
    opacity: kids(['stiffness_map', 'replay']).map(v => ['mean', 'std'].map(layer => {
               const ops = []; const n = node(['stiffness_map', 'replay', v, layer]);
               if (n) n.object.traverse(o => { if (o.isMesh) ops.push(o.material.opacity); }); return Math.max(...ops); })),
    panels: (() => {  // the last map version's two panels, their corners in normalised device coordinates
      const vs = kids(['stiffness_map', 'replay']); const V = viewer.camera.position.constructor;
      viewer.camera.updateMatrixWorld();
      return ['mean', 'std'].map(layer => { const n = node(['stiffness_map', 'replay', vs[vs.length - 1], layer]);
        const out = []; n.object.updateMatrixWorld(true);
        n.object.traverse(o => { if (!o.isMesh) return; o.geometry.computeBoundingBox(); const b = o.geometry.boundingBox;
          for (const x of [b.min.x, b.max.x]) for (const y of [b.min.y, b.max.y]) for (const z of [b.min.z, b.max.z]) {
            const q = new V(x, y, z).applyMatrix4(o.matrixWorld).project(viewer.camera); out.push([q.x, q.y, q.z]); } });
        return out; }); })(),
    legend_bottom_ndc: 1 - 2 * document.getElementById('tercap-legend').getBoundingClientRect().bottom / window.innerHeight,
    footfalls: footfalls.length,
    footfalls_visible: footfalls.filter(([leg, id]) => vis(['footfalls', leg, id])).length,
    arrows: kids(['contact_forces']).length,
    patch_outlines: kids(['rigid_patches']).length,
    paths: kids(['planned_paths']),
    legend: !!document.getElementById('tercap-legend'),
    camera_three: [cam.x, cam.y, cam.z],
    duration: viewer.animator.duration,
  };
}"""


def _scene_at(page, t):
    page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({t}); viewer.animator.update(); }}")
    return page.evaluate(SCENE)


def test_replay_html_shows_robot_map_footfalls_forces_and_paths_as_the_run_went(browser, replay):
    html, rows = replay
    assert rows, "the walk measured no footfall: nothing to check"
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    page.goto(html.as_uri())
    page.wait_for_function("() => typeof viewer !== 'undefined' && viewer.animator && viewer.animator.duration > 0",
                           timeout=120_000)
    start, end = _scene_at(page, 0.0), None
    mid = _scene_at(page, 0.5 * start["duration"])
    end = _scene_at(page, start["duration"])
    info = json.dumps({"start": start, "mid": mid, "end": end})
    assert start["robot"] > 0 and start["terrain"] >= 5, info        # the Daisy and the arena's pieces
    assert start["footfalls"] == len(rows), info                     # one marker per footfalls.csv row
    assert start["footfalls_visible"] == 0 and end["footfalls_visible"] == len(rows), info
    assert 0 < mid["footfalls_visible"] < len(rows), info             # each from when it was measured
    assert not start["live_map"] and start["live_map_meshes"] == 0, info  # the final map is not shown from frame 0
    versions = [v for v, _, _ in start["versions"]]
    assert len(versions) >= 2 and all(n >= 1 for _, _, n in start["versions"]), info  # each a coloured mesh
    shown_start = [v for v, shown, _ in start["versions"] if shown]
    shown_end = [v for v, shown, _ in end["versions"] if shown]
    assert shown_start == ["v0"] and shown_end == [versions[-1]] != shown_start, info  # the map changes
    assert start["patch_outlines"] == 2, info                        # the two planks framed above the map
    assert start["arrows"] == 6 and start["paths"] == ["path1"] and start["legend"], info
    assert all(mean < 1.0 and std == 1.0 for mean, std in start["opacity"]), info  # planks show through the mean
    x, y_up, z = start["camera_three"]                               # three.js is y-up: Drake z = y_up
    assert y_up > 3.0 and z > 0.0, info                              # above the arena, from its near side
    for corners in end["panels"]:                                    # mean and std panels in full view,
        assert corners and all(-1 < cx < 1 and -1 < cy < end["legend_bottom_ndc"] and -1 < cz < 1
                               for cx, cy, cz in corners), info      # below the legend
    page.close()


def test_a_meshcat_viewer_sees_the_robot_move_during_the_run(browser, tmp_path):
    """--meshcat is a live view: the frames go to the viewer as they are made, not only into the
    recording (it used to show the first frame only while the run went on)."""
    import re
    import subprocess
    import sys
    import time
    run = subprocess.Popen([sys.executable, "-m", "tercap_drake.cli", "walk", "--path", "straight", "--length", "1.0",
                            "--meshcat", "--out", str(tmp_path / "live")], stderr=subprocess.PIPE, text=True)
    try:
        url, t0 = None, time.monotonic()
        while url is None and time.monotonic() - t0 < 120:
            line = run.stderr.readline()
            found = re.search(r"Meshcat: (http://localhost:\d+)", line)
            url = found.group(1) if found else url
            assert line or run.poll() is None, "the walk ended before it gave a Meshcat URL"
        page = browser.new_page()
        page.goto(url)
        chassis = """() => { let n = viewer.scene_tree; for (const k of ['drake', 'visualizer', 'daisy', 'chassis'])
                       { n = n && n.children[k]; } return n ? n.object.position.x : null; }"""
        page.wait_for_function(f"() => ({chassis})() !== null", timeout=60_000)
        first = page.evaluate(chassis)
        page.wait_for_function(f"() => ({chassis})() > {first} + 0.05", timeout=90_000)  # it walks on, live
        page.close()
    finally:
        run.terminate()
        run.wait(timeout=60)
