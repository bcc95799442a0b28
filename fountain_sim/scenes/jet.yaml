# Ballistic spray: gravity, one nozzle and a floor; no pressure, so no neighbour grid is ever built.
name: jet
description: ballistic spray from one nozzle onto a floor, no pressure
domain: {min: [-3.0, -3.0, -0.1], max: [3.0, 3.0, 4.0]}
fluid: {rest_density: 1000.0, spacing: 0.02}
solver: none
effects: [gravity, floor]
time: {cfl: 0.4, dt_max: 0.001}
particles: {max_count: 5000, lifetime: 3.0}
emitter:
  position: [0.0, 0.0, 0.1]
  speeds: [5.0]
  angle_step: 0.7
  spread: 0.5
  jitter: 0.0
  rate: 400.0
floor: {height: 0.0, restitution: 0.0, friction: 1.0}
