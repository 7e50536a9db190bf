"""Runs: advancing a simulation or the robot, recording what it measures, and the output files
of each command (footfalls, trajectory, map, metrics, figures, replay)."""
