# Dataset presets: the six datasets of the paper's Table I, plus a tiny smoke preset.
#
# Every field not given takes the DatasetSpec default (forcealign/data/spec.py), which
# is the paper's section III-A: screw poses in a 10 cm x 10 cm envelope around the
# scene's nominal pose (x, y offsets in [-0.05, 0.05] m), screw angles in [-30, 30] deg
# (0.5236 rad), misalignments dx, dy in [-15, 15] mm and dtheta in [-30, 30] deg.
# counts are (x, y, theta) for screw_poses and (dx, dy, dtheta) for misalignments.
# "Large sets: linear interpolation between the bounds" -> sampling: grid.
# "Small sets: randomly sampled from the ranges" -> sampling: random, with the product
# of the counts drawn uniformly (every screw pose gets its own misalignments).
#
# How Table I's garbled text was read (columns: screw X, Y, angular positions;
# X, Y, angular misalignments; hours). The hours imply core-seconds per sample at the
# paper's 32 parallel simulations: hours * 3600 * 32 / samples.
#
#   fixed-xyt-l        "1 1 1 41 41 41 8.5"   -> 1 pose x 41^3 = 68,921; 14.2 core-s/sample
#   fixed-xyt-s        "1 1 1 11 11 11 0.1"   -> 1 pose x 11^3 = 1,331;  8.7 core-s/sample
#   unfixed-xy-xyt-l   "1 9 9 21 21 21 11"    -> read as 9 x 9 x 1 poses (the name says the angle
#                      is fixed, so the leading 1 is the angular column shifted to the front)
#                      x 21^3 = 750,141 samples. The 11 h do NOT fit this count (1.7 core-s
#                      per sample, against ~14 for the other large sets); 9 poses in all
#                      (83,349 samples, 15.2 core-s) would fit the time. We keep the count
#                      columns, the table's subject, literal; `--scale` makes it tractable.
#   unfixed-xy-xyt-s   "1 4 4 5 5 5 0.5"      -> same shift: 4 x 4 x 1 = 16 poses x 5^3 = 2,000
#                      samples; 28.8 core-s/sample (small runs carry start-up overhead).
#   unfixed-xyt-xyt-l  "unfixed-xyt-xyt- | 1 5 | 4 | 4 | 15 | 15 | 15 | 27.0": the "1" is the
#                      name's final "l" (the caption itself prints Large as "(1)"), so the
#                      counts are 5 x 4 x 4 = 80 poses x 15^3 = 270,000; 11.5 core-s/sample.
#   unfixed-xyt-xyt-s  "unfixed-xyt-xyt- | s 3 | 3 | 3 | 3 | 3 | 3 | 0.1": "s" is the name's
#                      suffix; 3 x 3 x 3 = 27 poses x 3^3 = 729 samples; 15.8 core-s/sample.
#
# paper_hours is Table I's collection time, kept for comparison in `forcealign datasets`.

presets:
  fixed-xyt-l:
    paper_hours: 8.5
    spec:
      description: Fixed screw pose, 41^3 grid of misalignments (training set).
      sampling: grid
      screw_poses: {kind: fixed, counts: [1, 1, 1]}
      misalignments: {counts: [41, 41, 41]}

  fixed-xyt-s:
    paper_hours: 0.1
    spec:
      description: Fixed screw pose, 1,331 random misalignments (test set).
      sampling: random
      seed: 1
      screw_poses: {kind: fixed, counts: [1, 1, 1]}
      misalignments: {counts: [11, 11, 11]}

  unfixed-xy-xyt-l:
    paper_hours: 11.0
    spec:
      description: 9 x 9 grid of screw x-y positions, 21^3 grid of misalignments each (training set).
      sampling: grid
      screw_poses: {kind: xy, counts: [9, 9, 1]}
      misalignments: {counts: [21, 21, 21]}

  # The reading of the same row that fits its 11 hours (15.2 core-s per sample, like the
  # other large sets): 9 screw poses in all, a 3 x 3 grid over the envelope (5 cm apart),
  # x 21^3 misalignments = 83,349 samples. Not a count printed in the table: the
  # literal 9 x 9 preset above stays the row's default.
  unfixed-xy-xyt-l9:
    paper_hours: 11.0
    spec:
      description: 3 x 3 grid of screw x-y positions (9 poses), 21^3 grid of misalignments each (the time-consistent reading).
      sampling: grid
      screw_poses: {kind: xy, counts: [3, 3, 1]}
      misalignments: {counts: [21, 21, 21]}

  unfixed-xy-xyt-s:
    paper_hours: 0.5
    spec:
      description: 16 random screw x-y positions, 125 random misalignments each (test set).
      sampling: random
      seed: 2
      screw_poses: {kind: xy, counts: [4, 4, 1]}
      misalignments: {counts: [5, 5, 5]}

  unfixed-xyt-xyt-l:
    paper_hours: 27.0
    spec:
      description: 5 x 4 x 4 grid of screw x-y-theta poses, 15^3 grid of misalignments each (training set).
      sampling: grid
      screw_poses: {kind: xyt, counts: [5, 4, 4]}
      misalignments: {counts: [15, 15, 15]}

  # Not in the paper: for the study of the x-y-theta row, as unfixed-xy-xyt-l9 is for the x-y
  # row: fewer screw poses on a grid, the row's own 15^3 misalignments each. 2 x 2 x 3 = 12
  # poses (x and y 10 cm apart, the rotations -30, 0 and 30 deg) x 3,375 = 40,500 samples:
  # the smallest such grid with two values on each position axis, three rotations and more
  # than the 30,000 samples the study's learning curve reaches. The xyt-grid task stands its
  # screws on these poses.
  unfixed-xyt-xyt-l12:
    spec:
      description: 2 x 2 x 3 grid of screw x-y-theta poses (12 poses), 15^3 grid of misalignments each (the x-y-theta study).
      sampling: grid
      screw_poses: {kind: xyt, counts: [2, 2, 3]}
      misalignments: {counts: [15, 15, 15]}

  unfixed-xyt-xyt-s:
    paper_hours: 0.1
    spec:
      description: 27 random screw x-y-theta poses, 27 random misalignments each (test set).
      sampling: random
      seed: 3
      screw_poses: {kind: xyt, counts: [3, 3, 3]}
      misalignments: {counts: [3, 3, 3]}

  # Not in the paper: 8 short, coarse-step episodes (~0.3 s each) to try the pipeline.
  smoke:
    spec:
      description: "Pipeline check, not for learning: 2^3 misalignment grid, 5 ms step, 1 s descent, 0.5 s settle."
      sampling: grid
      screw_poses: {kind: fixed, counts: [1, 1, 1]}
      misalignments: {counts: [2, 2, 2]}
      overrides:
        - simulation.time_step=0.005
        - probe.descent_duration=1.0
        - probe.settle_duration=0.5

  # Not in the paper: tilt-scan datasets for the scan-and-turn fastening strategy (README
  # "Unknown rotation"). Screw poses over the whole x-y-theta envelope, so one pair of
  # models serves every task; the scan and the target are in the estimate's frame E.
  # They run in the `scan` scenario preset: the default protocol with the scan, at the
  # 10 ms step a scan needs. Models trained on earlier scans keep what those recorded
  # (provenance.recorded_scenario).
  # The scan models learn from scans taken in a realistic cell (domain randomisation): each
  # scan in its own cell, drawn from presets/perturbations.yaml's realistic levels as the
  # fastening loop meets them. The loop re-tares the sensor before every descent, so what is
  # left of the bias is the tare's own error (0.1 N of noise over 10 readings, 0.03 N at 1
  # sigma, U(+-0.05 N)) and the drift since; the touch-off found the surface, so its height
  # is not drawn; the estimate's tails are the task's, not the cell's.
  scan-coarse:
    spec:
      description: Tilt scans over the full misalignment range (coarse model, first descent), each in a realistic cell.
      sampling: random
      seed: 11
      screw_poses: {kind: xyt, counts: [25, 1, 1]}
      misalignments: {counts: [100, 1, 1]}
      scenario: scan
      overrides: &realistic-cell-after-tare
        - perturbation.sensor.force_noise=0.1
        - perturbation.sensor.torque_noise=0.005
        - perturbation.sensor.force_bias=0.05
        - perturbation.sensor.torque_bias=0.002
        - perturbation.sensor.force_drift=0.017
        - perturbation.sensor.torque_drift=0.0006
        - perturbation.sensor.delay_steps=1
        - "perturbation.world.friction=[0.45, 0.8]"
        - "perturbation.world.modulus_scale=[0.5, 2.0]"
        - "perturbation.world.head_across_flats_error=[-0.00027, 0.0]"
        - "perturbation.world.socket_oversize=[0.0, 0.0003]"
        - perturbation.world.screw_tilt=0.035
        - perturbation.world.link_mass_error=0.1

  scan-fine:
    spec:
      description: Tilt scans within 3 mm of the head (fine model, after a re-alignment), each in a realistic cell.
      sampling: random
      seed: 12
      screw_poses: {kind: xyt, counts: [15, 1, 1]}
      misalignments: {counts: [100, 1, 1], dx_range: [-0.003, 0.003], dy_range: [-0.003, 0.003]}
      scenario: scan
      overrides: *realistic-cell-after-tare

  scan-coarse-s:
    spec:
      description: Held-out tilt scans over the full range (unseen data of the coarse model), each in a realistic cell.
      sampling: random
      seed: 13
      screw_poses: {kind: xyt, counts: [10, 1, 1]}
      misalignments: {counts: [40, 1, 1]}
      scenario: scan
      overrides: *realistic-cell-after-tare

  scan-fine-s:
    spec:
      description: Held-out tilt scans within 3 mm (unseen data of the fine model), each in a realistic cell.
      sampling: random
      seed: 14
      screw_poses: {kind: xyt, counts: [10, 1, 1]}
      misalignments: {counts: [30, 1, 1], dx_range: [-0.003, 0.003], dy_range: [-0.003, 0.003]}
      scenario: scan
      overrides: *realistic-cell-after-tare

  # The paper's method on x-y-theta under the same data budget (4,000 samples, random
  # over the same envelope as scan-coarse): the baseline beside scan-and-turn.
  paper-xyt-4k:
    spec:
      description: The paper's probe (no scan), 40 random x-y-theta screw poses x 100 random misalignments.
      sampling: random
      seed: 15
      screw_poses: {kind: xyt, counts: [40, 1, 1]}
      misalignments: {counts: [100, 1, 1]}

  # Not in the paper: the settled wrench over x-y at one screw pose, the head's rotation
  # matched (dtheta = 0), on a 0.5 mm grid over the whole +-15 mm noise range. Its rows
  # through the centre are the dense x and y sweeps; the best single-wrench estimator built
  # on it (forcealign.learn.ceiling) bounds what any method reading one settled wrench can do.
  wrench-map-xy:
    spec:
      description: Settled wrench on a 61 x 61 grid of x-y misalignments (0.5 mm), dtheta 0, the nominal screw pose.
      sampling: grid
      screw_poses: {kind: fixed, counts: [1, 1, 1]}
      misalignments: {counts: [61, 61, 1], dtheta_range: [0.0, 0.0]}
