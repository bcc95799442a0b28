# Example parameters file for the fountain_sim node (shipped as package data):
#   fountain_sim --ros-args --params-file fountain_sim/config/fountain_sim.yaml
#   launch_scripts/fountain --params-file fountain_sim/config/fountain_sim.yaml
# Keys are the node's parameters; `fountain_param describe /fountain_sim KEY` (or `ros2 param
# describe`) gives each one's unit, range and whether it is fixed when the scene loads.
# Engine keys must belong to the scene's components (the fountain scene has an emitter, jet has no
# pressure solver, ...); values here override the scene's own.
fountain_sim:
  ros__parameters:
    scene: fountain
    real_time_factor: 1.0
    publish_rate: 30.0      # Hz, /fountain/particles and /clock
    stats_rate: 5.0         # Hz, /fountain/stats
    frame_id: fountain
    emitter:
      rate: 300             # particles/s (an integer is fine for a double parameter)
      speeds: [4.0, 7.0]    # launch speed of each storey [m/s]
      spread: 0.02          # horizontal speed [m/s]
    particles:
      lifetime: 4.0         # s
      max_count: 8000       # size of the particle pool
    fluid:
      spacing: 0.025        # m; fixed when the scene loads: settable here, read-only afterwards
      viscosity: 0.002      # m^2/s
    gravity: [0.0, 0.0, -9.81]
