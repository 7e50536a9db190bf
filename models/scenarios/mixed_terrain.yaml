description: "Mattresses with wooden planks at scattered places (thesis 5.4.5 and 6.3 exp. 1, Figs 24, 27)."
arena: {size: [4.6, 4.6], resolution: 0.05}
layer_thickness: 0.2
default_material: mattress
patches:
  - {material: plank, center: [0.9, 3.6], size: [1.2, 0.3]}
  - {material: plank, center: [1.6, 1.3], size: [0.3, 1.2]}
  - {material: plank, center: [2.4, 3.0], size: [0.6, 0.6]}
  - {material: plank, center: [3.5, 1.0], size: [1.2, 0.3]}
  - {material: plank, center: [3.6, 3.9], size: [0.3, 1.2]}
  - {material: plank, center: [0.7, 0.9], size: [0.6, 0.3]}
  - {material: plank, center: [2.6, 2.0], size: [1.2, 0.3]}
start: {xy: [0.6, 0.6], yaw: 0.0}
