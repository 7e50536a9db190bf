"""A recorded run log played back as the robot block (wiring only; DESIGN: diagrams/): the log's
q, v, tau and orientation at its own times, and its recorded X_MB in place of a localisation.

    pipe = Pipeline(DiagramBuilder())
    AddLogPlayback(pipe, log)
    AddLocalisation(...) is not needed: pipe.X_MB_port is the log's X_MB.
"""

from tercap_drake.diagrams.pipeline import Pipeline
from tercap_drake.hardware_interface.log_playback import LogPlayback


def AddLogPlayback(pipe: Pipeline, log):
    pipe.robot = pipe.builder.AddNamedSystem("playback", LogPlayback(log))
    pipe.robot_kind = "playback"
    pipe.X_MB_port = pipe.robot.GetOutputPort("X_MB")
    return pipe.robot
