# The paper's protocol with our solver family: SAP at 1 ms, 4 s descent (30 mm approach
# in 30 % of it, then the contact phase) and a fixed 2 s settle. The fidelity guard
# (tests/test_fidelity.py) holds the cheap default to this.
simulation:
  solver: sap
  time_step: 0.001
  sap_near_rigid_threshold: 0.0
probe:
  descent_duration: 4.0
  approach_fraction: 0.3
  pickup_clearance: null
  settle_duration: 2.0
  stop_when_settled: false
