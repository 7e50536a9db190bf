"""The run configuration: one dataclass per stage, nested, loadable from one YAML file.

Stage: configuration. ``tercap <command> --config FILE`` loads a :class:`RunConfig`; every key
is optional and defaults to the thesis' values. Unknown keys and wrong types are errors naming
the key (``tercap_drake.config.load_typed``); so are values out of range (``VALUE_RULES``, checked
by :meth:`RunConfig.validate`: a negative noise or a zero gait period is refused before anything
is built, instead of failing deep inside a run). ``docs/configuration.md`` lists every key.
"""

import dataclasses
import math

from tercap_drake.config import RULES, ConfigError, load_typed, nonfinite_keys, rules_of, set_key
from tercap_drake.hardware_interface.hebi_system import HebiConfig
from tercap_drake.locomotion.gait import GaitConfig
from tercap_drake.mapping.gp_map import GpMapConfig
from tercap_drake.perception.contact import ContactConfig, ContactSensorConfig
from tercap_drake.perception.efsm import EfsmConfig
from tercap_drake.perception.localisation import (
    LcmPoseConfig,
    LegOdometryConfig,
    LocalisationConfig,
    TrackingCameraConfig,
)
from tercap_drake.perception.observer import ObserverConfig
from tercap_drake.perception.stiffness import StiffnessExtractorConfig
from tercap_drake.planning.planner_system import PlannerSystemConfig
from tercap_drake.robot.sim_robot import SimConfig

LOCALISATION_SOURCES = ("camera", "lcm", "odometry", "truth")

def _get(cfg, key: str):
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


def check_values(cfg) -> None:
    """Raise ConfigError naming the first key whose value is NaN, infinite (unless its field is
    ``unlimited``), above its field's ``max`` or out of its rule's range (the rules stand beside
    the fields: ``config.field(..., rule=..., max=...)``)."""
    unlimited = frozenset(rules_of(type(cfg), what="unlimited"))
    for key, bad in nonfinite_keys(cfg, unlimited=unlimited):
        raise ConfigError(f"{key}: is NaN" if math.isnan(bad) else f"{key}: must be finite, got {bad!r}")
    for key, top in rules_of(type(cfg), what="max").items():
        value = _get(cfg, key)
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if v > top:
                raise ConfigError(f"{key}: must be at most {top:g}, got {v!r}" if isinstance(top, float)
                                  else f"{key}: must be at most {top}, got {v!r}")
    for key, rule in rules_of(type(cfg)).items():
        ok = RULES[rule]
        value = _get(cfg, key)
        for i, v in enumerate(value if isinstance(value, (list, tuple)) else [value]):
            if not ok(v):
                where = f"{key}[{i}]" if isinstance(value, (list, tuple)) else key
                raise ConfigError(f"{where}: must be {rule}, got {v!r}")


@dataclasses.dataclass
class PerceptionConfig:
    """Perception stack (thesis 5.1-5.4). ``localisation``: ``camera`` is the tracked-camera frame
    chain of eq. 1 (in simulation the camera pose comes from the plant, with the noise and drift of
    ``camera``), ``lcm`` the same chain on a tracker's pose received over LCM (``lcm_pose``: motion
    capture or a VIO camera on the robot), ``odometry`` the vision-denied leg odometry with the
    IMU orientation (it cannot see sinkage), ``truth`` the simulator's pose (no localisation
    error at all)."""
    localisation: str = "camera"
    frames: LocalisationConfig = dataclasses.field(default_factory=LocalisationConfig)
    camera: TrackingCameraConfig = dataclasses.field(default_factory=TrackingCameraConfig)
    lcm_pose: LcmPoseConfig = dataclasses.field(default_factory=LcmPoseConfig)
    odometry: LegOdometryConfig = dataclasses.field(default_factory=LegOdometryConfig)
    observer: ObserverConfig = dataclasses.field(default_factory=ObserverConfig)
    contact: ContactConfig = dataclasses.field(default_factory=lambda: ContactConfig(
        mode="grf", hysteresis=True, f_on=8.0, f_off=4.0, release_samples=3))
    contact_sensor: ContactSensorConfig = dataclasses.field(default_factory=ContactSensorConfig)
    efsm: EfsmConfig = dataclasses.field(default_factory=EfsmConfig)
    extractor: StiffnessExtractorConfig = dataclasses.field(default_factory=StiffnessExtractorConfig)


@dataclasses.dataclass
class RunConfig:
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    perception: PerceptionConfig = dataclasses.field(default_factory=PerceptionConfig)
    mapping: GpMapConfig = dataclasses.field(default_factory=GpMapConfig)
    planner: PlannerSystemConfig = dataclasses.field(default_factory=PlannerSystemConfig)
    hardware: HebiConfig = dataclasses.field(default_factory=HebiConfig)

    def validate(self) -> "RunConfig":
        """Check names and value ranges (``ConfigError`` naming the key)."""
        check_values(self)
        if self.perception.localisation not in LOCALISATION_SOURCES:
            raise ConfigError(f"perception.localisation: '{self.perception.localisation}' is not one of "
                              f"{', '.join(LOCALISATION_SOURCES)}")
        from tercap_drake.robot.terrain import FOOT_GEOMETRIES
        if self.sim.contact.foot_geometry not in FOOT_GEOMETRIES:
            raise ConfigError(f"sim.contact.foot_geometry: '{self.sim.contact.foot_geometry}' is not one of "
                              f"{', '.join(FOOT_GEOMETRIES)}")
        from tercap_drake.robot.foot_mesh import FOOT_POLYHEDRA
        if self.sim.contact.soft_foot_faces not in FOOT_POLYHEDRA:
            raise ConfigError(f"sim.contact.soft_foot_faces: {self.sim.contact.soft_foot_faces!r} is not one of "
                              f"{', '.join(map(str, sorted(FOOT_POLYHEDRA)))}")
        if not (isinstance(self.sim.contact.shank_sides, int) and self.sim.contact.shank_sides >= 3):
            raise ConfigError(f"sim.contact.shank_sides: a prism needs an integer of at least 3 sides, "
                              f"got {self.sim.contact.shank_sides!r}")
        if self.perception.contact.mode not in ("grf", "sensor"):
            raise ConfigError(f"perception.contact.mode: '{self.perception.contact.mode}' is not grf or sensor")
        self._check_sections()
        return self

    def _check_sections(self) -> None:
        """The stages' own checks (names, cross-field rules), as ConfigErrors naming the section."""
        from tercap_drake.hardware_interface.hebi_system import validate_config
        from tercap_drake.mapping.gp_map import COMBINES
        from tercap_drake.perception.efsm import Phase
        from tercap_drake.planning.planner import LOCAL_PLANNERS, PLANNERS, canonical_planner
        from tercap_drake.planning.planner_objective import MATERN_NUS
        from tercap_drake.robot.daisy import NUM_LEGS
        checks = [("perception.contact", self.perception.contact.validate),
                  ("planner.planner", self.planner.planner.validate)]
        for where, check in checks:
            try:
                check()
            except ConfigError:
                raise
            except ValueError as e:
                raise ConfigError(f"{where}: {e}") from None
        try:
            validate_config(self.hardware)
        except ConfigError as e:  # its messages say "hebi.<key>"; here the section is "hardware"
            raise ConfigError(f"hardware.{str(e).removeprefix('hebi.')}") from None
        if self.perception.efsm.initial_phase not in Phase.__members__:
            raise ConfigError(f"perception.efsm.initial_phase: expected one of {', '.join(Phase.__members__)}, "
                              f"got {self.perception.efsm.initial_phase!r}")
        m = self.mapping
        if m.combine not in COMBINES:
            raise ConfigError(f"mapping.combine: expected {' or '.join(COMBINES)}, got {m.combine!r}")
        if m.num_legs != NUM_LEGS:
            raise ConfigError(f"mapping.num_legs: the Daisy has {NUM_LEGS} legs, got {m.num_legs}")
        if m.latency is not None and not m.latency >= 0:
            raise ConfigError(f"mapping.latency: must be null or non-negative, got {m.latency!r}")
        from tercap_drake.planning.planner_worker import WORKERS
        if self.planner.worker not in WORKERS:
            raise ConfigError(f"planner.worker: expected one of {', '.join(WORKERS)}, got {self.planner.worker!r}")
        if self.planner.kind not in PLANNERS:
            raise ConfigError(f"planner.kind: expected one of {', '.join(PLANNERS)}, got {self.planner.kind!r}")
        if canonical_planner(self.planner.kind) in LOCAL_PLANNERS and m.nu not in MATERN_NUS:
            raise ConfigError(f"mapping.nu: the CMA-ES planner's objective supports Matern nu "
                              f"{', '.join(map(str, MATERN_NUS))}, got {m.nu!r}")
        from tercap_drake.perception.stiffness import SCALES
        if self.perception.extractor.scale not in SCALES:
            raise ConfigError(f"perception.extractor.scale: expected {' or '.join(SCALES)}, "
                              f"got {self.perception.extractor.scale!r}")
        if len(self.perception.extractor.t_k) != NUM_LEGS:
            raise ConfigError(f"perception.extractor.t_k: expected {NUM_LEGS} values (one per leg), "
                              f"got {len(self.perception.extractor.t_k)}")

    def check_sim_step(self) -> None:
        """For simulations (the hardware ignores ``sim``): the plant must step at least as
        often as the loops that read it. A longer step holds each command for several control
        ticks and the sampled forces repeat (a 0.05 s step walks, but reads 7x too many
        footfalls). ConfigError naming the loop."""
        loops = [("gait.dt", self.gait.dt)] + [
            (f"1 / perception.{k}.rate_hz", 1.0 / getattr(self.perception, k).rate_hz)
            for k in ("observer", "contact", "efsm")]
        where, period = min(loops, key=lambda kv: kv[1])
        if self.sim.time_step > period * (1 + 1e-9):
            raise ConfigError(f"sim.time_step: {self.sim.time_step} s is longer than {where} = {period:.6g} s; "
                              f"the plant must step at least as often as the loops that read it")


def _value_rules() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {r: [] for r in RULES}
    for key, rule in rules_of(RunConfig).items():
        out[rule].append(key)
    return out


# Every key with a rule, by rule (read from the fields; for docs and tests).
VALUE_RULES = _value_rules()


def load_run_config(path=None, overrides=()) -> RunConfig:
    """The run configuration: defaults, then the file ``path``, then ``overrides`` (pairs of
    (dotted key, value) or (key, value, label) from ``--set`` and the command's flags), then
    validated. Every value passes the same checks wherever it came from."""
    cfg = load_typed(RunConfig, path=path) if path else RunConfig()
    for item in overrides:
        key, value, label = item if len(item) == 3 else (*item, "--set")
        set_key(cfg, key, value, label=label)
    try:
        return cfg.validate()
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}" if path and not overrides else str(e)) from None


def default_config_yaml() -> str:
    """Every key of the run configuration with its default, as YAML (docs/configuration.md)."""
    import yaml
    return yaml.safe_dump(dataclasses.asdict(RunConfig().validate()), sort_keys=False)


if __name__ == "__main__":
    print(default_config_yaml(), end="")
