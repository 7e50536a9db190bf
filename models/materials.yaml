# Terrain material presets (SI: modulus in Pa, dissipation in s/m, stiffness in N/m).
# Every patch is a box of the scenario's layer_thickness, so Drake's compliant-box stiffness
# E / (thickness / 2) is set by the modulus alone. The soft presets are calibrated so a Daisy
# foot under tripod-stance load perceives the thesis' stiffnesses (foam ~1.8 kN/m, mattress
# ~2.1-2.6 kN/m; sections 5.4.3-5.4.4); rigid presets sink < 2 mm. benchmarks/contact_settings.py
# and tests/test_terrain.py measure both.
materials:
  floor:    {hydroelastic_modulus: 1.0e8, dissipation: 2.0, friction: 0.8, point_stiffness: 1.0e6, relaxation_time: 0.005, rigid: true,  color: [0.80, 0.80, 0.78, 1.0]}
  plank:    {hydroelastic_modulus: 5.0e7, dissipation: 2.0, friction: 0.7, point_stiffness: 8.0e5, relaxation_time: 0.005, rigid: true,  color: [0.72, 0.53, 0.30, 1.0]}
  plate:    {hydroelastic_modulus: 1.0e8, dissipation: 2.0, friction: 0.5, point_stiffness: 1.0e6, relaxation_time: 0.005, rigid: true,  color: [0.70, 0.72, 0.78, 0.6]}
  foam:     {hydroelastic_modulus: 4.6e4, dissipation: 5.0, friction: 0.9, point_stiffness: 1800.0, relaxation_time: 0.02, rigid: false, color: [0.35, 0.55, 0.80, 1.0]}
  mattress: {hydroelastic_modulus: 5.9e4, dissipation: 5.0, friction: 0.9, point_stiffness: 2300.0, relaxation_time: 0.02, rigid: false, color: [0.55, 0.56, 0.60, 1.0]}
