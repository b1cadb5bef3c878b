# The default protocol with a tilt scan after the settle (ScanConfig's defaults), at the
# 10 ms step a scan needs: at 20 ms its 0.15 s tilts are 7.5 steps and its contact
# offsets stray ten times as far from the 1 ms reference scan (benchmarks/README.md,
# "Scan cost and fidelity"). The scan datasets and the scan-turn strategy run in it.
simulation:
  solver: sap
  time_step: 0.01
  sap_near_rigid_threshold: 0.0
probe:
  descent_duration: 2.8
  approach_fraction: 0.0
  pickup_clearance: 0.002
  settle_duration: 2.0
  stop_when_settled: true
  scan: {}
