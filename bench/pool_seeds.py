#!/usr/bin/env python3
"""Pools the chains of study runs made by separate commands into one table.

`reinbot-lab run table1|table2 --seeds ...` pools the seeds of one command. Seeds run by
different commands (say 0-2 in one folder, 3-4 in another) are pooled here from each row's
`results.json`. A chain's length is recovered from `chain_sr` (the share of chains that got at
least k tasks done). The avg len interval is a bootstrap over all chains (4,000 resamples,
seeded). Delta is each row's mean per-seed difference from GR-1 (all data) over the seeds both
have, with a 95% Student-t interval over those seeds: the interval that counts how training runs
vary, as `reinbot bench` prints it. Standard library only.

    python3 bench/pool_seeds.py runs/table1-long runs/table1-long-fresh

A folder given as FOLDER=TAG has its rows named "row [TAG]", so the same row trained under two
settings (say two reward configs) stays apart; a row already read from an earlier folder for
the same seed with the same results is skipped (a baseline copied into both). GR-1 reads no
reward, so GR-1 (all data) is the baseline of every row at every seed it has in any folder,
tagged or not. --baseline ROW compares every row with that one (its untagged row) instead:

    python3 bench/pool_seeds.py runs/table1-long-5to7 runs/table1-long-8to9 \
        runs/table1-untimed=untimed --baseline "ReinboT (dense, full)"

--eval NAME pools, instead of the study's own chains, the evaluation each row's folder holds
under NAME (`reinbot eval --checkpoint ROW/finetune --out ROW/NAME`, say in another scene); the
row's name and training seed come from the study's results.json beside it, and rows without
NAME are left out:

    python3 bench/pool_seeds.py runs/calvin-art-d-long --eval eval-A
"""

import argparse
import json
import random
import statistics
from pathlib import Path

BASELINE = "GR-1 (all data)"
# Student's t, 0.975 quantile, for 1..30 degrees of freedom (the table `reinbot bench` uses,
# reinbot-eval's stats.rs); above 30, its approximation 1.96 + 2.5 / dof.
T975 = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
]


def t975(dof):
    return T975[dof - 1] if dof <= len(T975) else 1.96 + 2.5 / dof


def chain_lengths(result):
    """Per chain, the tasks it completed (0..5), from the chain success rates."""
    n = result["chains"]
    sr = [1.0] + list(result["chain_sr"]) + [0.0]
    lengths = []
    for k in range(len(sr) - 1):
        count = round(n * (sr[k] - sr[k + 1]))
        lengths += [k] * count
    if len(lengths) != n:
        raise SystemExit(f"{result['policy']}: chain_sr does not add up to {n} chains")
    return lengths


def versus_baseline(results, baseline):
    """The mean per-seed difference from the baseline, its 95% t-interval and seeds ahead."""
    base = {r["seed"]: r["avg_seq_len"] for r in baseline}
    d = [r["avg_seq_len"] - base[r["seed"]] for r in results if r["seed"] in base]
    if not d:
        return "no shared seeds"
    mean = sum(d) / len(d)
    cell = f"{mean:+.2f}"
    if len(d) >= 2:
        half = t975(len(d) - 1) * statistics.stdev(d) / len(d) ** 0.5
        cell = f"**{cell}**" if mean - half > 0 else cell
        cell += f" ({mean - half:+.2f} … {mean + half:+.2f})"
    return f"{cell}, ahead on {sum(x > 0 for x in d)} of {len(d)}"


def same_run(a, b):
    """The same policy's evaluation read twice (a row copied into two folders)."""
    keys = ("policy", "seed", "chains", "avg_seq_len", "chain_sr")
    return all(a.get(k) == b.get(k) for k in keys)


def evaluation(row_result, path):
    """A `reinbot eval` output (one or more evaluation seeds) as a row's result: the chains of
    every evaluation seed, under the row's name and training seed."""
    runs = json.loads(path.read_text())["results"]
    chains = sum(r["chains"] for r in runs)
    # chain_sr of the pooled chains: each run's shares weighted by its chains.
    length = len(runs[0]["chain_sr"])
    chain_sr = [sum(r["chain_sr"][k] * r["chains"] for r in runs) / chains for k in range(length)]
    return {
        "policy": row_result["policy"],
        "seed": row_result["seed"],
        "chains": chains,
        "chain_sr": chain_sr,
        "avg_seq_len": sum(chain_sr),
        "scenes": sorted({r["scene"] for r in runs}),
    }


def read_rows(folders, eval_name=None):
    """Row name -> its results, one per seed, in the order the folders are given; and every
    result read, duplicates included, as policy -> seed -> results. With eval_name, each row's
    evaluation in that subfolder stands for its result."""
    rows, by_policy = {}, {}
    for folder in folders:
        path_part, _, tag = folder.partition("=")
        for path in sorted(Path(path_part).glob("seed-*/*/results.json")):
            result = json.loads(path.read_text())
            if eval_name:
                extra = path.parent / eval_name / "results.json"
                if not extra.exists():
                    continue
                result = evaluation(result, extra)
            by_policy.setdefault(result["policy"], {}).setdefault(result["seed"], []).append(result)
            if any(same_run(r, result) for found in rows.values() for r in found):
                continue
            name = f"{result['policy']} [{tag}]" if tag else result["policy"]
            if any(r["seed"] == result["seed"] for r in rows.get(name, [])):
                raise SystemExit(f"{name}: seed {result['seed']} appears twice")
            rows.setdefault(name, []).append(result)
    if not rows:
        what = f"seed-*/*/{eval_name}/results.json" if eval_name else "seed-*/*/results.json"
        raise SystemExit(f"no {what} under {', '.join(folders)}")
    return rows, by_policy


def baseline_runs(rows, by_policy, baseline):
    """The baseline's result per seed. GR-1 reads no reward, so a GR-1 baseline also takes the
    seeds it has only under a tag (a folder run with another reward config), wherever every
    run of it at that seed agrees; any other baseline is its untagged row alone."""
    found = {r["seed"]: r for r in rows.get(baseline, [])}
    if baseline.startswith("GR-1"):
        for seed, runs in by_policy.get(baseline, {}).items():
            if seed not in found and all(same_run(runs[0], r) for r in runs):
                found[seed] = runs[0]
    return list(found.values())


def is_baseline(results, base):
    return all(any(same_run(r, b) for b in base) for r in results)


def main(folders, baseline, eval_name):
    rows, by_policy = read_rows(folders, eval_name)
    if eval_name:
        scenes = sorted({s for found in rows.values() for r in found for s in r["scenes"]})
        print(f"{eval_name}: scene {', '.join(scenes)}\n")
    base = baseline_runs(rows, by_policy, baseline)
    rng = random.Random(0)
    print(f"| row | seeds | chains | avg len (95% CI) | per seed | Δ vs {baseline} (95% CI over seeds) |")
    print("|---|---|---|---|---|---|")
    for name, results in rows.items():
        results.sort(key=lambda r: r["seed"])
        chains = [x for r in results for x in chain_lengths(r)]
        means = sorted(
            sum(rng.choices(chains, k=len(chains))) / len(chains) for _ in range(4000)
        )
        mean = sum(chains) / len(chains)
        seeds = ", ".join(str(r["seed"]) for r in results)
        per_seed = " / ".join(f"{r['avg_seq_len']:.2f}" for r in results)
        print(
            f"| {name} | {seeds} | {len(chains)} | {mean:.2f} "
            f"({means[99]:.2f}–{means[3899]:.2f}) | {per_seed} | "
            + ("–" if not base or is_baseline(results, base) else versus_baseline(results, base))
            + " |"
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folders", nargs="+", help="study folders (FOLDER or FOLDER=TAG)")
    parser.add_argument("--baseline", default=BASELINE, help="the row every other is compared with")
    parser.add_argument(
        "--eval", dest="eval_name", help="pool each row's evaluation in this subfolder instead"
    )
    args = parser.parse_args()
    main(args.folders, args.baseline, args.eval_name)
