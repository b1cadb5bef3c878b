# Fastening tasks: the three screw-pose cases of the paper's Table III (section III-C).
#
# Every trial draws a true screw pose (offsets from the scenario's scene.screw_pose,
# uniform over the ranges of the axes `kind` varies) and a pose-estimate error
# (estimate = true + noise). Ranges not given here are taken from the task's training
# dataset preset in datasets.yaml, so the screw envelope (10 cm x 10 cm, +-30 deg) and the
# default noise (uniform in dx, dy in [-15, 15] mm, dtheta in [-30, 30] deg) are the very
# ranges the model was trained on.
#
# datasets: what `forcealign reproduce` collects for the task (train, and the "unseen"
# set of Table II). training: the training preset (training.yaml). paper: Table III.
# (Table II's paper losses live with the training code, forcealign.learn.report.)

tasks:
  fixed:
    description: One screw pose, the scene's nominal one.
    screw_poses: {kind: fixed}
    datasets: {train: fixed-xyt-l, unseen: fixed-xyt-s}
    training: fixed
    paper: {row: Fixed, success_rate: 0.975, mean_attempts: 1.02, trials: 200}

  xy:
    description: Screw x-y uniform in the 10 cm x 10 cm envelope around the nominal pose, rotation fixed.
    screw_poses: {kind: xy}
    datasets: {train: unfixed-xy-xyt-l, unseen: unfixed-xy-xyt-s}
    training: unfixed
    paper: {row: Unfixed (X-Y), success_rate: 0.99, mean_attempts: 1.95, trials: 200}

  xyt:
    description: Screw x-y in the envelope and rotation in [-30, 30] deg, all uniform.
    screw_poses: {kind: xyt}
    datasets: {train: unfixed-xyt-xyt-l, unseen: unfixed-xyt-xyt-s}
    training: unfixed
    paper: {row: Unfixed (X-Y-theta), success_rate: 0.0, mean_attempts: null, trials: 200}

  # Not in the paper: the x-y task with every screw standing on one of the 9 screw poses of
  # the time-consistent training set unfixed-xy-xyt-l9 (a 3 x 3 grid, 5 cm apart), the same
  # noise. With misalignments of at most 15 mm the tip position alone then says which
  # training pose the screw stands on, and so the misalignment; the uniform task (xy) asks
  # for the contact itself. Trial i differs from xy's trial i in the screw pose only.
  xy-grid:
    description: Screw x-y on the 3 x 3 grid of unfixed-xy-xyt-l9's screw poses, rotation fixed.
    screw_poses: {kind: xy, grid: [3, 3, 1]}
    datasets: {train: unfixed-xy-xyt-l9, unseen: unfixed-xy-xyt-s}
    training: unfixed
    paper: {row: Unfixed (X-Y), success_rate: 0.99, mean_attempts: 1.95, trials: 200}

  # Not in the paper: the x-y-theta task with every screw standing on one of the 12 screw poses
  # of unfixed-xyt-xyt-l12 (x and y 10 cm apart, rotations -30, 0 and 30 deg), the same noise:
  # where the x-y grid lets the tip position say the pose, does a rotation that is unknown
  # still defeat the paper's method?
  xyt-grid:
    description: Screw x-y-theta on the 2 x 2 x 3 grid of unfixed-xyt-xyt-l12's screw poses.
    screw_poses: {kind: xyt, grid: [2, 2, 3]}
    datasets: {train: unfixed-xyt-xyt-l12, unseen: unfixed-xyt-xyt-s}
    training: unfixed
    paper: {row: Unfixed (X-Y-theta), success_rate: 0.0, mean_attempts: null, trials: 200}
