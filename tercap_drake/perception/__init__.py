"""Perception stage (thesis chapter 5): localisation, end-effector state observer, contact
estimation, end-effector state machine and stiffness extractor."""
