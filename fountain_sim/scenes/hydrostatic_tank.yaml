# Water at rest in a closed-bottom tank: after settling, pressure at depth d is rho0 g d.
name: hydrostatic_tank
description: still water 0.3 m deep in a 0.3 m x 0.3 m tank
domain: {min: [-0.05, -0.05, -0.05], max: [0.35, 0.35, 0.5]}
fluid:
  rest_density: 1000.0
  spacing: 0.02
  kernel: cubic
  support_factor: 2.0
  stiffness: 85000.0        # Tait B [Pa]: sound speed 24 m/s = 10 x sqrt(2 g d)
  eos: tait
artificial_viscosity: {alpha: 0.5}      # strong damping: this case is about the state at rest; it acts on
                                        # fluid-wall pairs too (walls: 1), or the mirrored wall pressure pumps bursts
solver: wcsph
effects: [gravity, artificial_viscosity]
time: {cfl: 0.4, dt_max: 0.002}
particles: {max_count: 2000000, lifetime: 1000.0}
boundaries:
  - {type: box, min: [0.0, 0.0, 0.0], max: [0.3, 0.3, 0.45], open_top: true}
fluid_blocks:
  - {type: box, min: [0.0, 0.0, 0.0], max: [0.3, 0.3, 0.3]}
