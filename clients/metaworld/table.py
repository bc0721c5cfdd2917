"""The mixed-quality study's table (clients/metaworld/mixed.sh): each row's mean success over
tasks per seed, and its paired difference from GR-1 (all data) and from filtered BC, as the mean
over seeds of the per-seed difference with a 95% t-interval.

    python table.py OUT --seeds 0,1,2,3,4 --rows gr1,top50,reinbot,advantage,value-advantage
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

NAMES = {
    "gr1": "GR-1 (all data)",
    "top50": "GR-1 (top 50% by return)",
    "reinbot": "ReinboT (dense, full)",
    "advantage": "ReinboT + advantage (β 1, warm-up 1,000)",
    "value-advantage": "ReinboT value + advantage",
    "sparse-value": "ReinboT (sparse, value)",
    "outcome-advantage": "ReinboT + outcome advantage",
    "top50-advantage": "ReinboT + advantage on the top 50%",
    "top50-reinbot": "ReinboT (dense, full) on the top 50%",
}
# Two-sided 95% quantiles of Student's t by degrees of freedom.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
        10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110,
        18: 2.101, 19: 2.093, 20: 2.086, 25: 2.060, 30: 2.042}


def t975(df: int) -> float:
    return T975.get(df) or T975[max(k for k in T975 if k <= df)]


def points(x: float) -> str:
    """A difference in percentage points, signed, with a true minus."""
    return f"{100 * x:+.1f}".replace("-", "−")


def paired(a: list[float], b: list[float]) -> str:
    d = [x - y for x, y in zip(a, b)]
    n = len(d)
    mean = sum(d) / n
    if n < 2:
        return points(mean)
    sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1))
    h = t975(n - 1) * sd / math.sqrt(n)
    wins = sum(x > 0 for x in d)
    return f"{points(mean)} ({points(mean - h)} … {points(mean + h)}), {wins} of {n}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out")
    p.add_argument("--seeds", required=True)
    p.add_argument("--rows", required=True)
    a = p.parse_args()
    seeds = [int(s) for s in a.seeds.split(",") if s]
    rows = [r for r in a.rows.split(",") if r]
    success: dict[str, list[float]] = {}
    tasks: dict[str, dict[str, float]] = {}
    for row in rows:
        reports = []
        for seed in seeds:
            path = Path(a.out) / f"seed{seed}" / row / "metaworld.json"
            if not path.exists():
                print(f"{path} is missing: run clients/metaworld/mixed.sh for seed {seed}", file=sys.stderr)
                return 2
            reports.append(json.loads(path.read_text()))
        success[row] = [r["mean_success_rate"] for r in reports]
        names = list(reports[0]["tasks"])
        tasks[row] = {t: sum(r["tasks"][t]["success_rate"] for r in reports) / len(reports) for t in names}
    names = list(next(iter(tasks.values())))
    print(f"Success on held-out placements (%), seeds {a.seeds}; Δ in points, paired by seed (95% t-interval, seeds won).\n")
    print("| row | " + " | ".join(n.removesuffix("-v3") for n in names) + " | mean | Δ vs GR-1 (all data) | Δ vs filtered BC |")
    print("|---|" + "---|" * len(names) + "---|---|---|")
    for row in rows:
        cells = [f"{100 * tasks[row][t]:.0f}" for t in names]
        mean = sum(success[row]) / len(success[row])
        vs_gr1 = paired(success[row], success["gr1"]) if "gr1" in success and row != "gr1" else "–"
        vs_top = paired(success[row], success["top50"]) if "top50" in success and row != "top50" else "–"
        print(f"| {NAMES.get(row, row)} | " + " | ".join(cells) + f" | {100 * mean:.1f} | {vs_gr1} | {vs_top} |")
    print("\nPer seed (mean over tasks, %):\n")
    print("| row | " + " | ".join(f"seed {s}" for s in seeds) + " |")
    print("|---|" + "---|" * len(seeds))
    for row in rows:
        print(f"| {NAMES.get(row, row)} | " + " | ".join(f"{100 * x:.0f}" for x in success[row]) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
