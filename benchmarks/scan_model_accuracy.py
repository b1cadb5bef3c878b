"""How well the scan models place the head on held-out scans: x-y error percentiles.

    .venv/bin/python benchmarks/scan_model_accuracy.py --coarse models/scan-coarse --fine models/scan-fine \\
        --coarse-unseen data/scan-coarse-s --fine-unseen data/scan-fine-s

Prints, for each model on each held-out set, the median, 90th and 99th percentile of the
x-y error (mm) of the predicted misalignment in the estimate's frame, the scans filled
where a tilt located nothing as the fastening loop fills them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _common import machine
from forcealign.data import load_dataset
from forcealign.fasten.strategies import fill_lost_tilts
from forcealign.learn import load_model


def xy_errors(model_dir: Path, data_dir: Path) -> np.ndarray:
    arrays = load_dataset(data_dir).arrays(["scan", "misalignment_E"])
    scans = np.array([fill_lost_tilts(scan) for scan in arrays["scan"]])
    said = load_model(model_dir).estimate({"scan": scans})
    return np.hypot(*(said.mean[:, :2] - arrays["misalignment_E"][:, :2]).T) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name in ("coarse", "fine", "coarse-unseen", "fine-unseen"):
        parser.add_argument(f"--{name}", type=Path, required=True)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    print(f"{'model':<8} {'held-out set':<26} {'scans':>6} {'median':>8} {'p90':>8} {'p99':>8}  (x-y error, mm)")
    for label, model in (("coarse", args.coarse), ("fine", args.fine)):
        for data in (args.coarse_unseen, args.fine_unseen):
            error = xy_errors(model, data)
            p50, p90, p99 = np.percentile(error, [50, 90, 99])
            print(f"{label:<8} {str(data):<26} {len(error):>6} {p50:8.2f} {p90:8.2f} {p99:8.2f}")


if __name__ == "__main__":
    main()
