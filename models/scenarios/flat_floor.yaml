description: "Bare floor: the rigid reference of the stiffness scale (thesis 5.4.1)."
arena: {size: [4.6, 4.6], resolution: 0.05}
layer_thickness: 0.2
default_material: floor
start: {xy: [0.8, 2.3], yaw: 0.0}
