"""Property tests (issue 22 item 5): any configuration or scenario file either validates (and
then the pure computations a run starts with work on it) or is refused with one line naming the
file, a ConfigError (the CLI's exit 2), never another exception; any damaged run log is read
or refused naming its line, and ``repair`` always leaves a replayable log. Validation only (no
simulation): fast."""

import dataclasses
import json
import math
import typing

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from tercap_drake.config import ConfigError
from tercap_drake.hardware_interface.run_log import FIELDS, BadRunLog, RunLogWriter, read_run_log
from tercap_drake.robot import scenario as scn
from tercap_drake.run_config import RunConfig, load_run_config

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def leaf_keys(cls, prefix=""):
    """Dotted keys of every leaf field of a dataclass tree."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            yield from leaf_keys(tp, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}"


numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2 ** 70, 2 ** 70),
                    st.sampled_from([0, 1, -1, 0.5, 1e-300, 1e300, 1e308, 4294967296, 2.0, 250.0]))
scalars = st.one_of(numbers, st.booleans(), st.none(), st.text(max_size=8), st.sampled_from(["SWG", "grf", "camera"]))
values = st.one_of(scalars, st.lists(numbers, max_size=7), st.dictionaries(st.text(max_size=5), scalars, max_size=2))


def nest(key: str, value) -> dict:
    out = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def merge(a: dict, b: dict) -> dict:
    for k, v in b.items():
        a[k] = merge(a[k], v) if isinstance(a.get(k), dict) and isinstance(v, dict) else v
    return a


def refused_in_one_line(e: ConfigError, path) -> None:
    msg = str(e)
    assert "\n" not in msg and msg.startswith(str(path)), msg


CONFIG_KEYS = sorted(leaf_keys(RunConfig))


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(CONFIG_KEYS), values), min_size=1, max_size=4))
def test_any_config_file_validates_or_is_refused_in_one_line(tmp_path_factory, changes):
    data = {}
    for key, value in changes:
        merge(data, nest(key, value))
    path = tmp_path_factory.mktemp("cfg") / "run.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        cfg = load_run_config(path)
    except ConfigError as e:
        refused_in_one_line(e, path)
        return
    # what every run computes first from the configuration works on what validation let through
    assert cfg.gait.half_cycle_ticks >= 1
    assert all(math.isfinite(1.0 / getattr(cfg.perception, k).rate_hz) for k in ("observer", "contact", "efsm"))


@SETTINGS
@given(st.binary(max_size=64))
def test_any_bytes_as_a_config_file_are_read_or_refused_in_one_line(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("cfg") / "run.yaml"
    path.write_bytes(data)
    try:
        load_run_config(path)
    except ConfigError as e:
        refused_in_one_line(e, path)


BASE_SCENARIO = yaml.safe_load(scn.scenario_path("majority_mattress").read_text())
SCENARIO_KEYS = ["arena.size", "arena.resolution", "arena.margin", "layer_thickness", "floor_margin",
                 "default_material", "start.xy", "start.yaw", "patches", "buried", "name"]
ITEM_KEYS = ["material", "center", "size", "depth", "thickness"]
MATERIAL_FIELDS = [f.name for f in dataclasses.fields(scn.MaterialOverride)]


@st.composite
def scenario_changes(draw):
    data = json.loads(json.dumps(BASE_SCENARIO))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["top", "patch", "buried", "material"]))
        if kind == "top":
            merge(data, nest(draw(st.sampled_from(SCENARIO_KEYS)), draw(values)))
        elif kind in ("patch", "buried"):
            items = data.setdefault("patches" if kind == "patch" else "buried", [])
            if not isinstance(items, list) or not items or not isinstance(items[0], dict):
                items = data["patches" if kind == "patch" else "buried"] = [{"material": "plank"}]
            i = draw(st.integers(0, len(items) - 1))
            items[i][draw(st.sampled_from(ITEM_KEYS))] = draw(values)
        else:
            name = draw(st.sampled_from(["mattress", "foam", "plate", "goo"]))
            data.setdefault("materials", {}).setdefault(name, {})[draw(st.sampled_from(MATERIAL_FIELDS))] = draw(values)
    return data


@SETTINGS
@given(scenario_changes())
def test_any_scenario_file_validates_or_is_refused_in_one_line(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("scn") / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        sc = scn.load_scenario(path)
    except ConfigError as e:
        refused_in_one_line(e, path)
        return
    grid = scn.map_grid(sc)  # what a run builds first: the map grid and the terrain boxes
    assert 0 < grid.shape[0] * grid.shape[1] <= scn.MAX_MAP_CELLS
    assert scn.surface_boxes(sc)
    table = sc.material_table()
    assert all(table[b.material].hydroelastic_modulus > 0 for b in scn.surface_boxes(sc))


# --------------------------------------------------------------------------- run logs

N = 18
DT = 0.004


def tiny_log_lines(tmp_path, n=12):
    path = tmp_path / "clean.jsonl"
    rng = np.random.default_rng(0)
    with RunLogWriter(path, source="sim", rate_hz=250.0) as w:
        for k in range(n):
            w.write_sample(k * DT, rng.normal(size=N), rng.normal(size=N), rng.normal(size=N), [1.0, 0, 0, 0],
                           X_MB=np.r_[np.eye(3).ravel(), 1.0, 2.0, 0.3])
            if k == 5:
                w.write_event(k * DT, "notice", {"x": 1})
    return path.read_text().rstrip("\n").split("\n")


def damage(draw, lines):
    body = lines[1:]
    for _ in range(draw(st.integers(0, 6))):
        op = draw(st.sampled_from(["swap", "dup", "nan", "drop_field", "junk", "big_t", "shape", "delete", "value"]))
        if not body:
            break
        i = draw(st.integers(0, len(body) - 1))
        try:
            rec = json.loads(body[i])
        except ValueError:
            rec = None
        if op == "swap" and len(body) > 1:
            j = draw(st.integers(0, len(body) - 1))
            body[i], body[j] = body[j], body[i]
        elif op == "dup":
            body.insert(i, body[i])
        elif op == "delete":
            del body[i]
        elif op == "junk":
            body.insert(i, draw(st.sampled_from(["12", "[1, 2]", "null", '"x"', "\0\0\0", "{", "NaN", "{}"])))
        elif isinstance(rec, dict) and rec.get("type") == "sample":
            f = draw(st.sampled_from(list(FIELDS)))
            if op == "nan" and isinstance(rec.get(f), list) and rec[f]:
                rec[f][0] = float(draw(st.sampled_from(["nan", "inf", "-inf"])))
            elif op == "drop_field":
                rec.pop(draw(st.sampled_from(["t", *FIELDS])), None)
            elif op == "big_t":
                rec["t"] = draw(st.sampled_from([1e9, -1.0, float("nan"), "0.1", True, 1e308, 10 ** 400, None]))
            elif op == "shape" and isinstance(rec.get("q"), list):
                rec["q"] = rec["q"][:draw(st.integers(0, 17))]
            elif op == "value" and isinstance(rec.get("v"), list) and rec["v"]:
                rec["v"][0] = draw(st.sampled_from([10 ** 400, "1", None, [1.0], True]))
            body[i] = json.dumps(rec)
    return [lines[0], *body]


@SETTINGS
@given(st.data())
def test_any_damaged_log_is_read_or_refused_naming_the_line_and_repair_leaves_a_good_log(tmp_path_factory, data):
    d = tmp_path_factory.mktemp("log")
    lines = damage(data.draw, tiny_log_lines(d))
    path = d / "run.jsonl"
    path.write_text("\n".join(lines) + "\n")
    try:
        strict = read_run_log(path)
    except BadRunLog as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(f"{path}:"), msg
        strict = None
    log = read_run_log(path, repair=True)
    assert (strict is None) == (log.skipped > 0)
    t = log.t
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0) and (len(t) == 0 or 0 <= t[0] <= 1.0)
    assert np.all(np.diff(t) <= 1.0)
    for name in FIELDS:
        a = getattr(log, name)
        assert a.shape == (len(t), FIELDS[name]) and np.all(np.isfinite(a))
    assert log.skipped == sum(log.skipped_by.values())
    if strict is not None:
        assert np.array_equal(strict.t, log.t)


def test_a_repaired_tiny_log_replays_through_the_cli(tmp_path, capsys):
    """The end of the road for a damaged log: --repair replays it (exit 0) and counts what it left out."""
    from tercap_drake.cli import main
    lines = tiny_log_lines(tmp_path, n=40)
    lines[10], lines[11] = lines[11], lines[10]
    lines.insert(20, "[1, 2]")
    r = json.loads(lines[30])
    r["tau"][3] = float("nan")
    lines[30] = json.dumps(r)
    path = tmp_path / "run.jsonl"
    path.write_text("\n".join(lines) + "\n")
    assert main(["replay", str(path), "--out", str(tmp_path / "o")]) == 2
    assert main(["replay", str(path), "--repair", "--out", str(tmp_path / "r")]) == 0
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["skipped_by"] == {"out_of_order": 1, "not_an_object": 1, "non_finite": 1}
    assert m["nonfinite_feedback_samples"] >= 1  # the gap left by the NaN sample reads as missing feedback
