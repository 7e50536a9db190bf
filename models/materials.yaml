# Terrain material presets (SI: modulus in Pa, dissipation in s/m, stiffness in N/m).
# Every patch is a box of the scenario's layer_thickness, so Drake's compliant-box stiffness
# E / (thickness / 2) is set by the modulus alone: the moduli below are calibrated for the
# default 0.2 m layer (a thinner layer makes the same material stiffer, and a 0.1 m layer soft
# enough for these stiffnesses lets a loaded foot sink through). The soft presets are calibrated on a Daisy
# foot (0.05 m ball + lower shank) pressed statically with loads up to the tripod-stance load
# (tercap_drake/robot/sinkage.py): the least-squares slope of force against sinkage is ~2.4 kN/m for
# the mattress (thesis Table 5: 2.1-2.6 kN/m) and ~1.95 kN/m for foam (thesis Fig 22: ~1.8 kN/m).
# Both carry 2.5x the tripod load without the leg sinking through. The walking robot
# perceives higher, rate-dependent stiffnesses; `tercap calibrate` builds its per-leg scale.
# Rigid presets sink < 2 mm. tests/test_terrain.py checks all of this.
materials:
  floor:    {hydroelastic_modulus: 1.0e8, dissipation: 2.0, friction: 0.8, point_stiffness: 1.0e6, relaxation_time: 0.005, rigid: true,  color: [0.80, 0.80, 0.78, 1.0]}
  plank:    {hydroelastic_modulus: 5.0e7, dissipation: 2.0, friction: 0.7, point_stiffness: 8.0e5, relaxation_time: 0.005, rigid: true,  color: [0.72, 0.53, 0.30, 1.0]}
  plate:    {hydroelastic_modulus: 1.0e8, dissipation: 2.0, friction: 0.5, point_stiffness: 1.0e6, relaxation_time: 0.005, rigid: true,  color: [0.70, 0.72, 0.78, 0.6]}
  foam:     {hydroelastic_modulus: 3.6e+4, dissipation: 5.0, friction: 0.9, point_stiffness: 1800.0, relaxation_time: 0.02, rigid: false, color: [0.35, 0.55, 0.80, 1.0]}
  mattress: {hydroelastic_modulus: 5.6e+4, dissipation: 5.0, friction: 0.9, point_stiffness: 2300.0, relaxation_time: 0.02, rigid: false, color: [0.55, 0.56, 0.60, 1.0]}
