# Scales of `forcealign reproduce` (forcealign.pipeline.reproduce): how much of the paper to redo.
#
# datasets: the factor each Table I preset is shrunk by (DatasetSpec.scaled: every varied
# axis' count times the factor, rounded, at least 1); a preset not listed runs in full.
# epochs: per training preset; a preset not listed keeps its own (200 fixed, 1000 unfixed).
# trials: fastening trials per task (Table III; the paper ran 200). ensemble: networks per model.
# overrides (optional): scenario overrides for every dataset, and so for the fastening too.
# scan_turn: scan and turn beside the paper's method (pipeline.scales.ScanTurnScale): its scan
# sets (scan-coarse, scan-fine and their held-out sets, at the factors under datasets), its
# two models, the same trials on every task, and the ablation on x-y-theta's first trials.
# robustness: both methods' x-y-theta models in perturbed cells (pipeline.scales.RobustnessScale;
# default the realistic cell of presets/perturbations.yaml), on the same trials.
#
# Cost on an idle 2-core x86_64 machine: `make demo` from a fresh clone took 13.4 min of
# wall time, installation included (stages 711 s: collection 6.8 min, training 1.0 min,
# evaluation and ablation 3.8 min, figures and recordings 15 s), before its scan sets were
# collected in realistic cells and before the robustness rows; not measured since.

scales:
  demo:
    description: >-
      A few hundred probes per task and 20 trials each, to see every stage work in a few minutes
      (2 cores), the paper's method and scan and turn side by side. The paper's models are coarse:
      misalignment grids of 5-8 points per axis instead of 15-41, and 2 x 2 screw positions where
      the paper has 9 x 9, so only the fixed pose can be expected to fasten with them; scan and turn
      learns from 640 scans. The x-y study runs from the small scale up (or `forcealign xy-study`).
    datasets:
      fixed-xyt-l: 0.2         # 8^3 = 512 probes
      fixed-xyt-s: 0.45        # 5^3 = 125
      unfixed-xy-xyt-l: 0.25   # 2 x 2 screw positions x 5^3 = 500
      unfixed-xy-xyt-s: 0.5    # 2 x 2 x 3^3 = 108
      unfixed-xyt-xyt-l: 0.3   # 2 screw poses x 5^3 = 250
      unfixed-xyt-xyt-s: 0.5   # 2^3 x 2^3 = 64
      scan-coarse: 0.4         # 10 screw poses x 40 scans = 400
      scan-coarse-s: 0.3       # 3 x 12 = 36
      scan-fine: 0.4           # 6 x 40 = 240
      scan-fine-s: 0.3         # 3 x 9 = 27
    epochs: {unfixed: 500, scan: 300}   # demo only: the paper trains unfixed models 1000 epochs
    ensemble: 3
    trials: 20
    scan_turn: {ablation_trials: 10}
    robustness: {trials: 10}   # the realistic cell, both methods

  small:
    description: >-
      About an hour on 2 cores: grids of 7-16 points per axis, the full small (unseen) sets,
      the paper's epochs, 100 trials per task.
    datasets:
      fixed-xyt-l: 0.4         # 16^3 = 4,096
      unfixed-xy-xyt-l: 0.35   # 3 x 3 x 7^3 = 3,087
      unfixed-xyt-xyt-l: 0.5   # 3 x 2 x 2 x 8^3 = 6,144
    ensemble: 3
    trials: 100
    scan_turn: {ablation_trials: 100}   # the full scan sets: 2,500 + 1,500 scans
    robustness: {trials: 50}
    xy_study:                  # 3 x 3 screw poses x 7^3
      dataset: unfixed-xy-xyt-l
      study: {sizes: [1000, all], ablation_size: all, trials: 100}

  paper:
    description: >-
      The full Table I presets (about 1.1 million probes), the paper's epochs and 200 trials per
      task: days on one machine, meant for a cluster (--backend ray).
    datasets: {}
    ensemble: 3
    trials: 200
    scan_turn: {ablation_trials: 100}
    robustness: {trials: 200}
    xy_study:                  # the x-y row read as 9 poses x 21^3 (83,349), the reading its 11 h fit
      dataset: unfixed-xy-xyt-l9
      study: {sizes: [3000, 10000, 30000, all], ablation_size: all, trials: 200}
