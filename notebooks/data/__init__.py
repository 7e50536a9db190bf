"""Package data: recorded physics runs the notebooks and the measurement model read (installed as
``tercap_drake.notebook_data``; read with importlib.resources)."""
