# The defaults, spelled out. Contact parameters are Table IV's; the protocol is the cheap
# one the fidelity guard holds to the `reference` preset (README "Probe cost and fidelity").
simulation:
  solver: sap
  time_step: 0.02
  sap_near_rigid_threshold: 0.0
probe:
  descent_duration: 2.8
  approach_fraction: 0.0
  pickup_clearance: 0.002
  settle_duration: 2.0
  stop_when_settled: true
