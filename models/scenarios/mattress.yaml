description: "Arena covered with the reference mattress (thesis 5.4.4, Fig 23)."
arena: {size: [4.6, 4.6], resolution: 0.05}
layer_thickness: 0.2
default_material: mattress
start: {xy: [0.8, 2.3], yaw: 0.0}
