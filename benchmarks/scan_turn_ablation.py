"""What each ingredient of the scan-and-turn strategy buys, on the same xyt trials.

    .venv/bin/python benchmarks/scan_turn_ablation.py --coarse models/scan-coarse \
        --fine models/scan-fine --trials 100 --out eval/ablation

Variants (every one on trials 0 .. N-1 of seed 0, so the rows compare like for like):
  full         coarse + fine scan models, turn in place when the model says centred
  coarse-only  no fine model: the coarse model answers near the head too
  no-turn      never turn: the rotation is left to chance (the hexagon fits within +-13 deg)
  paper method with --paper-model: the paper's loop and settled-wrench model, no scan, no turn
Prints the Table III rows with the mean simulated seconds per trial.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from forcealign.evaluate import evaluate, read_results, summarise_first, table_iii
from forcealign.fasten import registry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--coarse", type=Path, required=True)
    parser.add_argument("--fine", type=Path, required=True)
    parser.add_argument("--paper-model", type=Path, help="a paper-method xyt model for the no-scan row")
    parser.add_argument("--full-eval", type=Path, help="a finished scan-turn evaluation of the task: its first trials are the full row")
    parser.add_argument("--paper-eval", type=Path, help="a finished paper-method evaluation of the task, instead of --paper-model")
    parser.add_argument("--task", default="xyt")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("eval/ablation"))
    args = parser.parse_args()

    variants = {
        "full": registry.method("scan-turn", args.coarse, args.fine),
        "coarse-only": registry.method("scan-turn", args.coarse),
        "no-turn": registry.method("scan-turn", args.coarse, args.fine, strategy_overrides=["turn=false"]),
    }
    rows, labels = [], []
    for name, method in variants.items():
        folder = args.out / name
        if name == "full" and args.full_eval is not None:
            rows.append(summarise_first(args.full_eval, args.task, args.trials))
            labels.append(f"{name} ({_seconds_per_trial(args.full_eval, args.trials):.1f} s sim/trial)")
            continue
        rows.append(evaluate(method.predictor, args.task, folder, trials=args.trials, workers=args.workers,
                             scenario=method.scenario, fastening=method.fastening, progress=False))
        labels.append(f"{name} ({_seconds_per_trial(folder, args.trials):.1f} s sim/trial)")
    if args.paper_eval is not None:
        rows.append(summarise_first(args.paper_eval, args.task, args.trials))
        labels.append(f"paper method ({_seconds_per_trial(args.paper_eval, args.trials):.1f} s sim/trial)")
    elif args.paper_model is not None:
        folder = args.out / "paper-method"
        paper = registry.method("paper", args.paper_model)
        rows.append(evaluate(paper.predictor, args.task, folder, trials=args.trials, workers=args.workers,
                             scenario=paper.scenario, fastening=paper.fastening, progress=False))
        labels.append(f"paper method ({_seconds_per_trial(folder, args.trials):.1f} s sim/trial)")
    print(f"{args.task}, {args.trials} trials, seed 0")
    print(table_iii(rows, labels))


def _seconds_per_trial(folder: Path, trials: int) -> float:
    results = [r for r in read_results(folder).values() if r.trial_id < trials]
    return sum(r.sim_time for r in results) / len(results)


if __name__ == "__main__":
    main()
