"""Mapping stage (thesis chapter 6): the Gaussian-process stiffness map, its LeafSystem, files
and scoring against a scenario's ground truth."""
