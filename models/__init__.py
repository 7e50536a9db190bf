"""Package data: the Daisy model, terrain material presets, scenarios and the stiffness scale
(installed as ``tercap_drake.models``; read with importlib.resources)."""
