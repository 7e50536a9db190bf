description: "Arena covered with foam (the deformable terrain of thesis 5.3.4, Fig 6)."
arena: {size: [4.6, 4.6], resolution: 0.05}
layer_thickness: 0.2
default_material: foam
start: {xy: [0.8, 2.3], yaw: 0.0}
