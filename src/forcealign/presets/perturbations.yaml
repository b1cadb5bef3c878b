# Perturbations for `forcealign robustness`: each at a realistic level and at twice it.
# `scenario` lines are dotted overrides of the scenario (its `perturbation` section,
# forcealign.scenario.PerturbationConfig); `task` lines of the task. Sources: the
# README "Robustness" section, where each level is discussed.
perturbations:
  wrench-noise:
    description: white noise on every wrench reading, per axis
    source: >-
      Robotiq FT 300-S: readings after zeroing vary by 0.05-0.17 N and 0.001-0.010 N m
      (ros-industrial-attic/robotiq PR 215), quantized to 0.01 N / 0.001 N m at 100 Hz (FT 300-S
      manual 4.4.2); ATI Axia80: unloaded jumps above 0.05 % of full scale are abnormal
      (0.25 N / 0.01 N m for SI-500-20; Ethernet Axia manual 14.5)
    realistic:
      scenario: [perturbation.sensor.force_noise=0.1, perturbation.sensor.torque_noise=0.005]
    twice:
      scenario: [perturbation.sensor.force_noise=0.2, perturbation.sensor.torque_noise=0.01]
  wrench-bias:
    description: >-
      the sensor's bias: what is left since the cell's last tare (per trial, per axis of the sensor
      frame), drifting on through the trial as a random walk
    source: >-
      no vendor drift figure found; a UR e-Series sensor drifted 4 N in 5 minutes unmoved
      (Universal_Robots_ROS_Driver 633), about 0.05 N per degree C on another (whole-body-estimators
      PR 45): a sensor tared a few minutes before keeps a fraction of a newton. The walk is sized to
      reach that fraction (0.3 N, 0.01 N m at 1 sigma) in 5 minutes: 0.017 N and 0.0006 N m per
      square root of a second, a thirteenth of the UR sensor's warm-up drift
    realistic:
      scenario: [perturbation.sensor.force_bias=0.3, perturbation.sensor.torque_bias=0.01,
                 perturbation.sensor.force_drift=0.017, perturbation.sensor.torque_drift=0.0006]
    twice:
      scenario: [perturbation.sensor.force_bias=0.6, perturbation.sensor.torque_bias=0.02,
                 perturbation.sensor.force_drift=0.034, perturbation.sensor.torque_drift=0.0012]
  sensor-delay:
    description: the sensor's filter and transport lag, in readings of the simulation step (10 ms in the scan models' scenario)
    source: >-
      FT 300-S streams at 100 Hz (one 10 ms sample behind at best); ATI Mini45 with an 8-frame
      running average at 2.5 kHz lags 1.4 ms; drake-iiwa-driver filters velocities at 40 Hz
    realistic:
      scenario: [perturbation.sensor.delay_steps=1]
    twice:
      scenario: [perturbation.sensor.delay_steps=2]
  friction:
    description: the socket-head friction coefficient, drawn per trial (the models learned 0.7)
    source: >-
      steel on steel 0.45-0.8 dry (engineering tables); fastener friction classes VDI 2230 A-D
      0.04-0.35 with lubrication or coatings
    realistic:
      scenario: ["perturbation.world.friction=[0.45, 0.8]"]
    twice:
      scenario: ["perturbation.world.friction=[0.2, 0.9]"]
  contact-stiffness:
    description: the hydroelastic modulus, drawn log-uniformly per trial around Table IV's 5 GPa
    source: no measured source; the modulus is the simulation's contact parameter (an assumption)
    realistic:
      scenario: ["perturbation.world.modulus_scale=[0.5, 2.0]"]
    twice:
      scenario: ["perturbation.world.modulus_scale=[0.25, 4.0]"]
  head-tolerance:
    description: the head's across-flats size, up to its standard's tolerance under nominal
    source: ISO 4014/4017 hex heads of 13-18 mm across flats may be up to 0.27 mm under size
    realistic:
      scenario: ["perturbation.world.head_across_flats_error=[-0.00027, 0.0]"]
    twice:
      scenario: ["perturbation.world.head_across_flats_error=[-0.00054, 0.0]"]
  worn-socket:
    description: a socket worn oversize
    source: no source found for ISO 691 opening tolerances; 0.3 mm of wear is an assumption
    realistic:
      scenario: ["perturbation.world.socket_oversize=[0.0, 0.0003]"]
    twice:
      scenario: ["perturbation.world.socket_oversize=[0.0, 0.0006]"]
  screw-tilt:
    description: the screw axis tilted about a random horizontal axis
    source: the issue's 2 degrees (a screw seated in a tilted or burred hole)
    realistic:
      scenario: [perturbation.world.screw_tilt=0.035]
    twice:
      scenario: [perturbation.world.screw_tilt=0.07]
  surface-height:
    description: the real surface height off the configured one
    source: the issue's 2 mm (fixture and part tolerances, a depth estimate's error)
    realistic:
      scenario: [perturbation.world.surface_height_error=0.002]
    twice:
      scenario: [perturbation.world.surface_height_error=0.004]
  estimate-tails:
    description: a few per cent of estimates off by 15-25 mm, beyond the training range
    source: the issue's "a few per cent of trials beyond +-15 mm"; no vision-error-tail source found
    realistic:
      task: [noise.tail_fraction=0.05]
    twice:
      task: [noise.tail_fraction=0.1]
  arm-mass:
    description: every arm link's real mass off its model's
    source: the issue's 10 %; the SDF's link masses sum to 19.1 kg against KUKA's 23.9 kg with cabling
    realistic:
      scenario: [perturbation.world.link_mass_error=0.1]
    twice:
      scenario: [perturbation.world.link_mass_error=0.2]
  # Everything above at once, each drawn per trial from its own stream: a real cell is
  # never off-nominal in one way at a time.
  realistic-cell:
    description: every perturbation above at once, each drawn per trial
    source: the sources of each perturbation it combines (above)
    combines: [wrench-noise, wrench-bias, sensor-delay, friction, contact-stiffness, head-tolerance, worn-socket, screw-tilt,
               surface-height, estimate-tails, arm-mass]
