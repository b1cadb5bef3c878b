"""Collection throughput: samples/s with 1 and 2 workers, the scaling ratio, and
core-seconds per sample against the paper's ~14 (Table I: fixed-xyt-l, 68,921 samples
in 8.5 h on 32 parallel simulations).

    python benchmarks/collection_throughput.py                      # fixed-xyt-s at scale 0.2 (8 samples)
    python benchmarks/collection_throughput.py --scale 0.3 --workers 1 2
    python benchmarks/collection_throughput.py --full --out data/fixed-s   # the whole preset, resumable
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from forcealign.data import collect, load_dataset, preset

PAPER_CORE_SECONDS = 8.5 * 3600 * 32 / 68_921


def measure(spec, workers: int, folder: Path, backend: str) -> dict:
    report = collect(spec, folder, workers=workers, backend=backend, progress=False)
    dataset = load_dataset(folder)
    compute = dataset.arrays(["compute_time"], only_ok=False)["compute_time"]
    return {
        "workers": workers,
        "samples": report.simulated,
        "failed": report.failed,
        "wall_s": report.wall_seconds,
        "samples_per_s": report.simulated / report.wall_seconds,
        # Worker start-up (importing Drake, building the diagram) is inside wall_s, not compute_time.
        "core_s_per_sample_episode": float(np.mean(compute)),
        "core_s_per_sample_wall": workers * report.wall_seconds / report.simulated,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="fixed-xyt-s")
    parser.add_argument("--scale", type=float, default=0.2)
    parser.add_argument("--override", action="append", default=[], help="scenario override, e.g. simulation.time_step=0.005")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--backend", choices=["process", "ray"], default="process")
    parser.add_argument("--full", action="store_true", help="collect the whole preset into --out with the largest worker count")
    parser.add_argument("--out", type=Path, help="dataset folder for --full (resumable)")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()

    spec = preset(args.preset, scale=1.0 if args.full else args.scale)
    spec = spec.with_overrides(args.override)
    print(f"{spec.name}: {spec.sample_count} samples, overrides {list(spec.overrides)}, {os.cpu_count()} CPUs")

    if args.full:
        if args.out is None:
            parser.error("--full needs --out")
        workers = max(args.workers)
        report = collect(spec, args.out, workers=workers, backend=args.backend)
        results = {"preset": spec.name, "workers": workers, "planned": report.planned, "skipped": report.skipped,
                   "simulated": report.simulated, "ok": report.ok, "failed": report.failed,
                   "wall_s_this_run": report.wall_seconds}
        print(json.dumps(results, indent=2))
    else:
        runs = []
        with tempfile.TemporaryDirectory() as tmp:
            for workers in args.workers:
                run = measure(spec, workers, Path(tmp) / f"w{workers}", args.backend)
                runs.append(run)
                print(f"{workers} worker(s): {run['samples_per_s']:.3f} samples/s, wall {run['wall_s']:.1f} s, "
                      f"{run['core_s_per_sample_episode']:.2f} core-s/sample (episode), "
                      f"{run['core_s_per_sample_wall']:.2f} (wall x workers), {run['failed']} failed")
        base = runs[0]
        for run in runs[1:]:
            ratio = run["samples_per_s"] / base["samples_per_s"]
            print(f"scaling {base['workers']} -> {run['workers']} workers: x{ratio:.2f} "
                  f"(ideal x{run['workers'] / base['workers']:.0f})")
        print(f"paper: {PAPER_CORE_SECONDS:.1f} core-s/sample; here: {base['core_s_per_sample_episode']:.2f}")
        results = {"preset": spec.name, "runs": runs, "paper_core_s_per_sample": PAPER_CORE_SECONDS}
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
