"""Offline replay diagram: a run log played back through observer, contact estimation, EFSM,
stiffness extractor and GP mapper (wiring only). The recorded X_MB replaces the localisation."""

from pydrake.systems.analysis import Simulator

from tercap_drake.diagrams.pipeline import PipelineDiagram
from tercap_drake.hardware_interface.log_playback import LogPlayback


class ReplayDiagram(PipelineDiagram):
    def __init__(self, log, config, grid):
        self.log = log
        super().__init__(config, perception=True)
        self.add_mapper(grid)

    def _add_robot(self):
        return self.builder.AddNamedSystem("playback", LogPlayback(self.log))

    def _feedforward_needed(self) -> bool:
        return False

    def _add_localisation(self, pcfg):
        return self.robot.GetOutputPort("X_MB")

    def build(self):
        self.diagram = self.builder.Build()
        self.simulator = Simulator(self.diagram)
        return self.diagram, self.simulator
