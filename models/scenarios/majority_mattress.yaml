description: "Mostly mattress with a few planks and steel plates hidden under the mattress (thesis 6.3 exp. 2, Fig 29)."
arena: {size: [4.6, 4.6], resolution: 0.05}
layer_thickness: 0.2
default_material: mattress
patches:
  - {material: plank, center: [1.2, 3.7], size: [1.2, 0.3]}
  - {material: plank, center: [3.7, 1.4], size: [0.3, 1.2]}
buried:
  - {material: plate, center: [3.2, 3.3], size: [0.4, 0.4], depth: 0.02}
  - {material: plate, center: [1.4, 1.5], size: [0.4, 0.4], depth: 0.02}
start: {xy: [0.6, 0.6], yaw: 0.0}
