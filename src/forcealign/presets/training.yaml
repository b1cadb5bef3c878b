# Training presets (forcealign.learn.config.load_training_config). Paper III-B:
# 200 epochs for the fixed screw pose, 1000 for the unfixed poses; everything
# else is TrainingConfig's defaults, the paper's network.
fixed:
  epochs: 200
unfixed:
  epochs: 1000
# Not in the paper: the tilt-scan models of the scan-and-turn strategy. They read only
# the scan and predict the misalignment in the estimate's frame (README "Unknown rotation").
# The turn finds the rotation, so Eq. 3's angle term is all but switched off (a scan of a
# hexagon cannot tell +theta from -theta, and fitting it cost x-y accuracy); a patience of
# 200 epochs keeps the plateau schedule from stalling the noisy validation loss early.
scan:
  epochs: 1000
  features:
    inputs: [scan]
    target: misalignment_E
  loss:
    radius: 1.0e-6
  optimiser:
    plateau_patience: 200
