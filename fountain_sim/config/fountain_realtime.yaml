# The fountain as it runs in real time on 2 cores with the bridge on (README, Speed: the block
# realtime-dfsph-t2-cfl0.8-closing, written by `fountain_bench realtime --solver dfsph --threads 2
# --cfl 0.8 --step-speed closing ...`):
#   launch_scripts/fountain --params-file fountain_sim/config/fountain_realtime.yaml
# DFSPH instead of the scene's WCSPH, at twice the scene's time-step factor, the step sized by the
# speeds at which particles close in rather than by the jets' own speed. What that costs in accuracy:
# README, What accuracy costs (its time.cfl and time.step_speed lines).
fountain_sim:
  ros__parameters:
    scene: fountain
    solver: dfsph
    threads: 2
    time:
      cfl: 0.8
      dt_max: 0.004         # s: the scene's 0.002 scaled with the factor, as the accuracy sweep does
      step_speed: closing
