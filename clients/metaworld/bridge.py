"""Meta-World bridge: mixed-quality LeRobot v3 data from Meta-World's scripted experts, and
evaluation of a reinbot policy served by `reinbot serve` on the same tasks.

    python bridge.py collect --out DIR [--tasks reach-v3,button-press-v3,drawer-open-v3]
                             [--episodes 10] [--noise 0,0.1,0.3] [--seed 0]
    python bridge.py evaluate --port 8000 [--tasks ...] [--episodes 10] [--seed 0]

Both sides use one conversion to reinbot's conventions (`to_reinbot_state`,
`to_reinbot_action` and back), so a policy trained on the collected data acts correctly:
- state: Meta-World's 39-value observation with the gripper opening (index 3, 0 closed ..
  1 open) mapped to [-1, 1], named `gripper_open`; reinbot reads the gripper's place from the
  feature names.
- action: [dx, dy, dz, grip] with the grip's sign flipped (reinbot: +1 opens; Meta-World:
  +1 closes).

Episodes end at the task's success (plus `--tail` steps) or after `--max-steps`. Collection
uses MT1 tasks 0..24 of each environment (object and goal placements); evaluation uses 25..49,
placements the policy has not seen.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
import warnings
from pathlib import Path

import numpy as np

warnings.filterwarnings("ignore", message="Constant")

DEFAULT_TASKS = "reach-v3,button-press-v3,drawer-open-v3"
INSTRUCTIONS = {
    "reach-v3": "reach the goal position",
    "push-v3": "push the puck to the goal",
    "pick-place-v3": "pick up the puck and place it at the goal",
    "button-press-v3": "press the button",
    "button-press-topdown-v3": "press the button from the top",
    "drawer-open-v3": "open the drawer",
    "drawer-close-v3": "close the drawer",
    "door-open-v3": "open the door",
    "window-open-v3": "open the window",
    "window-close-v3": "close the window",
}
FPS = 80  # Meta-World: frame_skip 5 at a 2.5 ms MuJoCo step
COLLECT_PLACEMENTS = range(0, 25)
EVAL_PLACEMENTS = range(25, 50)
STATE_NAMES = (
    ["hand_x", "hand_y", "hand_z", "gripper_open"]
    + [f"object_{i}" for i in range(14)]
    + ["prev_hand_x", "prev_hand_y", "prev_hand_z", "prev_gripper"]
    + [f"prev_object_{i}" for i in range(14)]
    + ["goal_x", "goal_y", "goal_z"]
)
ACTION_NAMES = ["dx", "dy", "dz", "gripper_open"]


def instruction(env_name: str) -> str:
    return INSTRUCTIONS.get(env_name, env_name.removesuffix("-v3").replace("-", " "))


def to_reinbot_state(obs: np.ndarray) -> np.ndarray:
    s = np.asarray(obs, dtype=np.float32).copy()
    s[3] = 2.0 * s[3] - 1.0
    return s


def to_reinbot_action(a: np.ndarray) -> np.ndarray:
    out = np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)
    out[3] = -out[3]
    return out


def from_reinbot_action(a: np.ndarray) -> np.ndarray:
    out = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    out[3] = -out[3]
    return out


def make_env(env_name: str, seed: int):
    import metaworld

    mt1 = metaworld.MT1(env_name, seed=seed)
    env = mt1.train_classes[env_name]()
    return env, mt1.train_tasks


def expert_for(env_name: str):
    from metaworld.policies import ENV_POLICY_MAP

    return ENV_POLICY_MAP[env_name]()


# --------------------------------------------------------------------------------------------
# collect


def rollout(env, expert, rng, noise, max_steps, tail):
    """One episode of the expert under Gaussian action noise: (states, actions, success)."""
    obs, _ = env.reset()
    states, actions = [], []
    success, after = False, 0
    for _ in range(max_steps):
        a = np.clip(expert.get_action(obs), -1.0, 1.0)
        if noise > 0:
            a = np.clip(a + rng.normal(0.0, noise, size=a.shape), -1.0, 1.0)
        states.append(to_reinbot_state(obs))
        actions.append(to_reinbot_action(a))
        obs, _, _, truncated, info = env.step(a)
        if info.get("success", 0.0) > 0.5:
            success = True
        if success:
            after += 1
            if after > tail:
                break
        if truncated:
            break
    return np.stack(states), np.stack(actions), success


def stats_of(x: np.ndarray) -> dict:
    x = x.astype(np.float64)
    out = {
        "min": x.min(0).tolist(),
        "max": x.max(0).tolist(),
        "mean": x.mean(0).tolist(),
        "std": x.std(0).tolist(),
        "count": [int(x.shape[0])],
    }
    for q in (1, 10, 50, 90, 99):
        out[f"q{q:02d}"] = np.quantile(x, q / 100.0, axis=0).tolist()
    return out


def write_lerobot(out: Path, episodes: list[dict], seed: int) -> None:
    """Writes a LeRobot v3.0 dataset (one data file), staged in a sibling folder and renamed."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tasks = sorted({e["task"] for e in episodes})
    task_index = {t: i for i, t in enumerate(tasks)}
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "data/chunk-000").mkdir(parents=True)
    (tmp / "meta/episodes/chunk-000").mkdir(parents=True)

    cols = {k: [] for k in ["state", "action", "success", "done", "timestamp", "frame", "episode", "index", "task"]}
    ep_rows = {k: [] for k in ["episode_index", "tasks", "length", "from", "to"]}
    start = 0
    for i, e in enumerate(episodes):
        n = len(e["actions"])
        cols["state"].extend(e["states"])
        cols["action"].extend(e["actions"])
        cols["success"].extend([e["success"]] * n)
        cols["done"].extend([False] * (n - 1) + [True])
        cols["timestamp"].extend((np.arange(n) / FPS).astype(np.float32).tolist())
        cols["frame"].extend(range(n))
        cols["episode"].extend([i] * n)
        cols["index"].extend(range(start, start + n))
        cols["task"].extend([task_index[e["task"]]] * n)
        ep_rows["episode_index"].append(i)
        ep_rows["tasks"].append([e["task"]])
        ep_rows["length"].append(n)
        ep_rows["from"].append(start)
        ep_rows["to"].append(start + n)
        start += n

    states = np.stack(cols["state"]).astype(np.float32)
    actions = np.stack(cols["action"]).astype(np.float32)

    def fixed(x: np.ndarray):
        return pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1), pa.float32()), x.shape[1])

    data = pa.table(
        {
            "observation.state": fixed(states),
            "action": fixed(actions),
            "next.success": pa.array(cols["success"], pa.bool_()),
            "next.done": pa.array(cols["done"], pa.bool_()),
            "timestamp": pa.array(cols["timestamp"], pa.float32()),
            "frame_index": pa.array(cols["frame"], pa.int64()),
            "episode_index": pa.array(cols["episode"], pa.int64()),
            "index": pa.array(cols["index"], pa.int64()),
            "task_index": pa.array(cols["task"], pa.int64()),
        }
    )
    pq.write_table(data, tmp / "data/chunk-000/file-000.parquet")
    n_eps = len(episodes)
    pq.write_table(
        pa.table(
            {
                "episode_index": pa.array(ep_rows["episode_index"], pa.int64()),
                "tasks": pa.array(ep_rows["tasks"], pa.list_(pa.string())),
                "length": pa.array(ep_rows["length"], pa.int64()),
                "data/chunk_index": pa.array([0] * n_eps, pa.int64()),
                "data/file_index": pa.array([0] * n_eps, pa.int64()),
                "dataset_from_index": pa.array(ep_rows["from"], pa.int64()),
                "dataset_to_index": pa.array(ep_rows["to"], pa.int64()),
                "meta/episodes/chunk_index": pa.array([0] * n_eps, pa.int64()),
                "meta/episodes/file_index": pa.array([0] * n_eps, pa.int64()),
            }
        ),
        tmp / "meta/episodes/chunk-000/file-000.parquet",
    )
    pq.write_table(
        pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())}),
        tmp / "meta/tasks.parquet",
    )

    def scalar(dtype):
        return {"dtype": dtype, "shape": [1], "names": None}

    info = {
        "codebase_version": "v3.0",
        "robot_type": "sawyer",
        "fps": FPS,
        "features": {
            "observation.state": {"dtype": "float32", "shape": [states.shape[1]], "names": STATE_NAMES},
            "action": {"dtype": "float32", "shape": [actions.shape[1]], "names": ACTION_NAMES},
            "next.success": scalar("bool"),
            "next.done": scalar("bool"),
            "timestamp": scalar("float32"),
            "frame_index": scalar("int64"),
            "episode_index": scalar("int64"),
            "index": scalar("int64"),
            "task_index": scalar("int64"),
        },
        "total_episodes": n_eps,
        "total_frames": int(states.shape[0]),
        "total_tasks": len(tasks),
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "splits": {"train": f"0:{n_eps}"},
    }
    (tmp / "meta/info.json").write_text(json.dumps(info, indent=2))
    stats = {
        "observation.state": stats_of(states),
        "action": stats_of(actions),
        "timestamp": stats_of(np.asarray(cols["timestamp"])[:, None]),
        "frame_index": stats_of(np.asarray(cols["frame"])[:, None]),
    }
    (tmp / "meta/stats.json").write_text(json.dumps(stats))
    # reinbot's optional per-episode record: where each episode came from (LeRobot readers
    # ignore it; reinbot's `dataset info` and the reward plots use it).
    meta = [
        {
            "episode_index": i,
            "source": "expert" if e["noise"] == 0 and e["success"] else ("noisy" if e["success"] else "failed"),
            "sim_task": e["env"],
            "noise": e["noise"],
            "success": e["success"],
            "subgoals": [],
        }
        for i, e in enumerate(episodes)
    ]
    (tmp / "meta/reinbot.json").write_text(json.dumps({"episodes": meta, "seed": seed}))
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old)
    else:
        tmp.rename(out)


def collect(args) -> int:
    tasks = [t for t in args.tasks.split(",") if t]
    noise_levels = [float(x) for x in args.noise.split(",") if x]
    rng = np.random.default_rng(args.seed)
    episodes = []
    t0 = time.time()
    for env_name in tasks:
        env, placements = make_env(env_name, args.seed)
        expert = expert_for(env_name)
        for noise in noise_levels:
            ok = 0
            for k in range(args.episodes):
                env.set_task(placements[COLLECT_PLACEMENTS[k % len(COLLECT_PLACEMENTS)]])
                states, actions, success = rollout(env, expert, rng, noise, args.max_steps, args.tail)
                ok += success
                episodes.append(
                    {
                        "env": env_name,
                        "task": instruction(env_name),
                        "noise": noise,
                        "success": bool(success),
                        "states": states,
                        "actions": actions,
                    }
                )
            print(f"{env_name:24s} noise {noise:<4} success {ok}/{args.episodes}", flush=True)
    write_lerobot(Path(args.out), episodes, args.seed)
    frames = sum(len(e["actions"]) for e in episodes)
    print(
        f"wrote {args.out}: {len(episodes)} episodes, {frames} frames in {time.time() - t0:.0f} s",
        flush=True,
    )
    return 0


# --------------------------------------------------------------------------------------------
# evaluate


def evaluate(args) -> int:
    from openpi_client import websocket_client_policy

    policy = websocket_client_policy.WebsocketClientPolicy(host=args.host, port=args.port, api_key=args.api_key)
    meta = policy.get_server_metadata()
    if meta.get("image_keys"):
        print(f"the served policy wants cameras {meta['image_keys']}; this bridge is state-only", file=sys.stderr)
        return 2
    state_key, prompt_key = meta["state_key"], meta["prompt_key"]
    tasks = [t for t in args.tasks.split(",") if t]
    results = {}
    t0 = time.time()
    for env_name in tasks:
        env, placements = make_env(env_name, args.seed)
        successes, lengths = 0, []
        for k in range(args.episodes):
            env.set_task(placements[EVAL_PLACEMENTS[k % len(EVAL_PLACEMENTS)]])
            obs, _ = env.reset()
            success, plan, step = False, [], 0
            for step in range(args.max_steps):
                if not plan:
                    out = policy.infer(
                        {
                            state_key: to_reinbot_state(obs),
                            prompt_key: instruction(env_name),
                            "reset": step == 0,
                        }
                    )
                    plan = list(out["actions"][: max(1, args.replan)])
                obs, _, _, truncated, info = env.step(from_reinbot_action(plan.pop(0)))
                if info.get("success", 0.0) > 0.5:
                    success = True
                    break
                if truncated:
                    break
            successes += success
            lengths.append(step + 1)
        results[env_name] = {
            "episodes": args.episodes,
            "successes": successes,
            "success_rate": successes / max(1, args.episodes),
            "mean_steps": float(np.mean(lengths)),
        }
        print(f"{env_name:24s} success {successes}/{args.episodes}", flush=True)
    mean = float(np.mean([r["success_rate"] for r in results.values()]))
    report = {"tasks": results, "mean_success_rate": mean, "seconds": time.time() - t0, "seed": args.seed}
    print(json.dumps(report))
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2))
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="write a mixed-quality LeRobot v3 dataset")
    c.add_argument("--out", required=True)
    c.add_argument("--tasks", default=DEFAULT_TASKS, help="comma-separated Meta-World v3 env names")
    c.add_argument("--episodes", type=int, default=10, help="episodes per task and noise level")
    c.add_argument("--noise", default="0,0.1,0.3", help="action-noise std levels, comma-separated")
    c.add_argument("--max-steps", type=int, default=200)
    c.add_argument("--tail", type=int, default=10, help="steps recorded after success")
    c.add_argument("--seed", type=int, default=0)
    e = sub.add_parser("evaluate", help="success rates of a policy served by `reinbot serve`")
    e.add_argument("--host", default="localhost")
    e.add_argument("--port", type=int, default=8000)
    e.add_argument("--api-key", default=None)
    e.add_argument("--tasks", default=DEFAULT_TASKS)
    e.add_argument("--episodes", type=int, default=10, help="episodes per task")
    e.add_argument("--max-steps", type=int, default=200)
    e.add_argument("--replan", type=int, default=1, help="actions of each chunk executed before asking again")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--out", default=None, help="also write the report here (JSON)")
    a = p.parse_args()
    return collect(a) if a.cmd == "collect" else evaluate(a)


if __name__ == "__main__":
    sys.exit(main())
