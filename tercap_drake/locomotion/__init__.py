"""Locomotion (thesis 7.5): the tripod gait controller and the base paths it follows."""
