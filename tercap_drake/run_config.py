"""The run configuration: one dataclass per stage, nested, loadable from one YAML file.

Stage: configuration. ``tercap <command> --config FILE`` loads a :class:`RunConfig`; every key
is optional and defaults to the thesis' values. Unknown keys and wrong types are errors naming
the key (``tercap_drake.config.load_typed``). ``docs/configuration.md`` lists every key.
"""

import dataclasses

from hardware_interface.hebi_system import HebiConfig
from tercap_drake.config import ConfigError, load_typed
from tercap_drake.contact import ContactConfig, ContactSensorConfig
from tercap_drake.efsm import EfsmConfig
from tercap_drake.gait import GaitConfig
from tercap_drake.gp_map import GpMapConfig
from tercap_drake.localisation import LegOdometryConfig, LocalisationConfig, TrackingCameraConfig
from tercap_drake.observer import ObserverConfig
from tercap_drake.planner_system import PlannerSystemConfig
from tercap_drake.sim_robot import SimConfig
from tercap_drake.stiffness import StiffnessExtractorConfig

LOCALISATION_SOURCES = ("camera", "odometry", "truth")


@dataclasses.dataclass
class PerceptionConfig:
    """Perception stack (thesis 5.1-5.4). ``localisation``: ``camera`` is the tracked-camera frame
    chain of eq. 1 (in simulation the camera pose comes from the plant, with the noise and drift of
    ``camera``), ``odometry`` the vision-denied leg odometry with the IMU orientation, ``truth`` the
    simulator's pose (no localisation error at all)."""
    localisation: str = "camera"
    frames: LocalisationConfig = dataclasses.field(default_factory=LocalisationConfig)
    camera: TrackingCameraConfig = dataclasses.field(default_factory=TrackingCameraConfig)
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
        if self.perception.localisation not in LOCALISATION_SOURCES:
            raise ConfigError(f"perception.localisation: '{self.perception.localisation}' is not one of "
                              f"{', '.join(LOCALISATION_SOURCES)}")
        if self.perception.contact.mode not in ("grf", "sensor"):
            raise ConfigError(f"perception.contact.mode: '{self.perception.contact.mode}' is not grf or sensor")
        # The extractor's duration check follows the gait's half cycle and its longest wait for
        # a landing foot (Check 2).
        g = self.gait
        self.perception.extractor.half_cycle = g.period / 2 + g.double_support
        self.perception.extractor.wait_allowance = g.probe_depth / g.probe_speed if g.probe_speed > 0 else 0.0
        return self


def load_run_config(path=None) -> RunConfig:
    return (load_typed(RunConfig, path=path) if path else RunConfig()).validate()


def default_config_yaml() -> str:
    """Every key of the run configuration with its default, as YAML (docs/configuration.md)."""
    import yaml
    return yaml.safe_dump(dataclasses.asdict(RunConfig().validate()), sort_keys=False)


if __name__ == "__main__":
    print(default_config_yaml(), end="")
