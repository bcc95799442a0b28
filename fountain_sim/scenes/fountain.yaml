# The report's fountain (Bonnail & Hayes 2021, sec. 2.3-2.5), z-up: one nozzle, two storeys launched at
# 4 and 7 m/s, angles advancing by 10 rad per particle, horizontal speed 1/50 m/s, jitter h/8,
# recycling after a lifetime, and a basin that starts with water in it.
name: fountain
description: two-storey fountain from the original report, basin with initial water
domain: {min: [-1.5, -1.5, -0.05], max: [1.5, 1.5, 3.0]}
fluid:
  rest_density: 1000.0
  spacing: 0.025
  kernel: cubic
  support_factor: 2.0
  stiffness: 60000.0        # Tait B [Pa]: sound speed 20 m/s, about 3x the fastest jet
  eos: tait
  viscosity: 0.002          # the report's Laplacian viscosity [m^2/s]
solver: wcsph
effects: [gravity, viscosity, floor]   # floor: the ground around the basin, for splashes
gravity: [0.0, 0.0, -9.81]
time: {cfl: 0.4, dt_max: 0.002}
particles: {max_count: 8000, lifetime: 4.0}
emitter:
  position: [0.0, 0.0, 0.33]
  speeds: [4.0, 7.0]
  angle_step: 10.0
  spread: 0.02
  jitter: 0.00625           # h/8 with the support radius h = 0.05 m
  rate: 300.0
  generation_step: 0
  clearance: 0.5
floor: {height: 0.0, restitution: 0.0, friction: 1.0}
boundaries:
  - {type: basin, center: [0.0, 0.0, 0.0], radius: 0.4, height: 0.25}
  - {type: nozzle, position: [0.0, 0.0, 0.3], radius: 0.03, height: 0.3}
fluid_blocks:
  - {type: basin, depth: 0.08}
