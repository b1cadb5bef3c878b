# The default protocol (every field not given here keeps its default) with a tilt scan
# after the settle, at the 10 ms step a scan needs: at 20 ms its 0.15 s tilts are 7.5
# steps and its contact offsets stray ten times as far from the 1 ms reference scan
# (docs/speed-and-fidelity.md). Each tilt is held 0.3 s and read as the mean of its last
# 15 readings (0.15 s): a real sensor's 0.1 N of noise moves a single reading's contact
# offset by about 2 mm, the mean's by 0.6 mm, and by 0.15 s into the hold the offsets have
# settled to within a tenth of a millimetre (docs/robustness.md). The scan datasets and
# the scan-turn strategy run in it.
simulation:
  time_step: 0.01
probe:
  scan:
    hold_duration: 0.3
    read_samples: 15
