# Training presets (forcealign.learn.config.load_training_config). Paper III-B:
# 200 epochs for the fixed screw pose, 1000 for the unfixed poses; everything
# else is TrainingConfig's defaults, the paper's network.
fixed:
  epochs: 200
unfixed:
  epochs: 1000
