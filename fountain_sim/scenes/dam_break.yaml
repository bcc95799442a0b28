# Martin & Moyce (1952) dam break: a water column of width a = 0.5 m and height 2a collapses along a
# flat floor. A slab 0.25 m deep with free-slip side walls makes it the quasi-2D experiment.
# Non-dimensional time T = t sqrt(2 g / a), front Z = x_front / a (data: fountain_sim/data/).
name: dam_break
description: collapse of a water column of width a = 0.5 m, height 2a (Martin & Moyce 1952)
domain: {min: [-0.1, -0.1, -0.1], max: [8.1, 0.35, 1.4]}
fluid:
  rest_density: 1000.0
  spacing: 0.05
  kernel: cubic
  support_factor: 2.0
  stiffness: 280000.0       # Tait B [Pa]: sound speed 44 m/s = 10 x sqrt(2 g 2a)
  eos: tait
artificial_viscosity: {alpha: 0.02}
solver: wcsph
effects: [gravity, artificial_viscosity]
time: {cfl: 0.4, dt_max: 0.002}
particles: {max_count: 2000000, lifetime: 1000.0}
boundaries:
  - {type: box, min: [0.0, 0.0, 0.0], max: [8.0, 0.25, 1.3], open_top: true}
fluid_blocks:
  - {type: box, min: [0.0, 0.0, 0.0], max: [0.5, 0.25, 1.0]}
