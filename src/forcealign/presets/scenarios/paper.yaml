# The paper's exact simulation settings (Table IV): TAMSI at 1 ms, 4 s descent + 2 s settle.
# TAMSI is deprecated in Drake 1.51 and lets a resting bit creep; see README "Solver choice".
simulation:
  solver: tamsi
  time_step: 0.001
probe:
  descent_duration: 4.0
  approach_fraction: 0.3
  pickup_clearance: null
  settle_duration: 2.0
  stop_when_settled: false
