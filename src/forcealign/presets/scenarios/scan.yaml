# The default protocol (every field not given here keeps its default) with a tilt scan
# after the settle (ScanConfig's defaults), at the 10 ms step a scan needs: at 20 ms its
# 0.15 s tilts are 7.5 steps and its contact offsets stray ten times as far from the 1 ms
# reference scan (benchmarks/README.md). The scan datasets and the scan-turn strategy run in it.
simulation:
  time_step: 0.01
probe:
  scan: {}
