"""The run configuration: one dataclass per stage, nested, loadable from one YAML file.

Stage: configuration. ``tercap <command> --config FILE`` loads a :class:`RunConfig`; every key
is optional and defaults to the thesis' values. Unknown keys and wrong types are errors naming
the key (``tercap_drake.config.load_typed``).
"""

import dataclasses

from tercap_drake.config import load_typed
from tercap_drake.gait import GaitConfig
from tercap_drake.sim_robot import SimConfig


@dataclasses.dataclass
class RunConfig:
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)


def load_run_config(path=None) -> RunConfig:
    return load_typed(RunConfig, path=path) if path else RunConfig()
