# SPlisHSPlasH's packaged dam break (data/Scenes/DamBreakModel.json) scaled to particle radius 0.015 m:
# the case `fountain_bench peers` runs on both solvers. A 32^3 block at 0.03 m spacing (32,768 particles)
# in a closed box 4 x 1.5 x 3 m inside (SPlisHSPlasH is y-up: its 4 x 3 x 1.5), support radius 0.06 m,
# viscosity 0.01. The block stands 0.06 m (two spacings, on the lattice) off the left wall and the floor
# (the original: 0.05 m) and is centred across the tank. This file is the WCSPH variant (stiffness
# 50,000 Pa, gamma 7, fixed 0.5 ms step); the DFSPH variant overrides solver and time step.
name: peers_dam_break
description: SPlisHSPlasH's dam break at radius 0.015 m (32,768 particles), for fountain_bench peers
domain: {min: [-2.1, -0.85, -0.1], max: [2.1, 0.85, 3.1]}
fluid:
  rest_density: 1000.0
  spacing: 0.03
  kernel: cubic
  support_factor: 2.0
  stiffness: 50000.0
  eos: tait
  viscosity: 0.01
solver: wcsph
effects: [gravity, viscosity]
gravity: [0.0, 0.0, -9.81]
time: {cfl: 1.0, dt_max: 0.0005}
particles: {max_count: 32768, lifetime: 1000.0}
boundaries:
  - {type: box, min: [-2.0, -0.75, 0.0], max: [2.0, 0.75, 3.0], open_top: false}
fluid_blocks:
  - {type: box, min: [-1.94, -0.48, 0.06], max: [-0.98, 0.48, 1.02]}
