"""Meta-World bridge: mixed-quality LeRobot v3 data from Meta-World's scripted experts, written
by lerobot's own writer, and evaluation of a policy served by `reinbot serve` on the same tasks.

    python bridge.py collect --out DIR --writer-python LEROBOT_PY [--camera corner] [--size 84]
                             [--tasks drawer-close-v3,...] [--episodes 10] [--noise 0,0.1,0.3]
                             [--bias 0.5] [--policy-port 8000 --policy-episodes 10]
    python bridge.py evaluate --port 8000 [--camera corner] [--tasks ...] [--episodes 10]

Nothing is converted: the data are Meta-World's own, and so is what the served policy gets
and sends back.
- state: the 39-value observation (hand xyz, the gripper opening in 0..1 at index 3, the
  objects, the previous step's copy of those, the goal);
- action: [dx, dy, dz, grip] with a continuous grip where +1 closes;
- camera: one of Meta-World's cameras (`corner` by default, 84x84 like lerobot's Meta-World
  env), turned upright, stored as `observation.images.<name>` video; `--camera none` for
  state only.

`collect` runs under the Meta-World venv and hands the episodes to `bridge.py write` under a
Python with lerobot 0.6.1 (`--writer-python`), which calls `LeRobotDataset.create` /
`add_frame` / `save_episode` / `finalize` as a user's recording script would.

Mixed-quality data beside the noisy experts: `--bias` levels run the expert with a constant
push of that size in a random direction of the hand (drawn per episode), and `--policy-port`
records `--policy-episodes` rollouts per task of a policy served there (a weak trained one: the
paper's failure data), under `--policy-noise`, successes and failures kept.

Episodes end at the task's success (plus `--tail` steps) or after `--max-steps`. Collection
uses MT1 tasks 0..24 of each environment (object and goal placements); evaluation uses 25..49,
placements the policy has not seen.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

warnings.filterwarnings("ignore", message="Constant")
os.environ.setdefault("MUJOCO_GL", "egl")

DEFAULT_TASKS = "drawer-close-v3,button-press-topdown-v3,reach-v3"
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
    ["hand_x", "hand_y", "hand_z", "gripper_opening"]
    + [f"object_{i}" for i in range(14)]
    + ["prev_hand_x", "prev_hand_y", "prev_hand_z", "prev_gripper_opening"]
    + [f"prev_object_{i}" for i in range(14)]
    + ["goal_x", "goal_y", "goal_z"]
)
ACTION_NAMES = ["dx", "dy", "dz", "grip"]


def instruction(env_name: str) -> str:
    return INSTRUCTIONS.get(env_name, env_name.removesuffix("-v3").replace("-", " "))


def make_env(env_name: str, seed: int):
    import metaworld

    mt1 = metaworld.MT1(env_name, seed=seed)
    env = mt1.train_classes[env_name]()
    return env, mt1.train_tasks


def expert_for(env_name: str):
    from metaworld.policies import ENV_POLICY_MAP

    return ENV_POLICY_MAP[env_name]()


class Camera:
    """One of the scene's cameras, rendered offscreen at `size`², upright.

    Shadows, reflections and the skybox are off and the offscreen buffer is the frame's size:
    on a software GL (llvmpipe, as on CI) that takes a frame from ~105 ms to ~14 ms.
    """

    def __init__(self, env, name: str, size: int):
        import mujoco

        self.mujoco, self.env, self.name = mujoco, env, name
        model = env.model
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = max(size, 1)
        model.vis.global_.offheight = max(size, 1)
        self.renderer = mujoco.Renderer(model, size, size)

    def frame(self) -> np.ndarray:
        flags = self.mujoco.mjtRndFlag
        self.renderer.update_scene(self.env.data, camera=self.name)
        for f in (flags.mjRND_SHADOW, flags.mjRND_REFLECTION, flags.mjRND_SKYBOX):
            self.renderer.scene.flags[f] = 0
        # Meta-World's cameras look at the table upside down.
        return np.ascontiguousarray(self.renderer.render()[::-1, ::-1])

    def close(self) -> None:
        # Freed here, not at interpreter exit, where mujoco's EGL context can no longer be freed.
        self.renderer.close()


def camera_of(env, args) -> Camera | None:
    return None if args.camera == "none" else Camera(env, args.camera, args.size)


# --------------------------------------------------------------------------------------------
# collect


def rollout(env, act, camera, rng, noise, max_steps, tail, bias=None) -> dict:
    """One episode of `act(obs, look, step)` under Gaussian action noise and a constant `bias`,
    as Meta-World reports it."""
    obs, _ = env.reset()
    states, actions, frames, rewards, successes = [], [], [], [], []
    success, after = False, 0
    for step in range(max_steps):
        frame = camera.frame() if camera is not None else None
        a = np.clip(act(obs, lambda: frame, step), -1.0, 1.0)
        if bias is not None:
            a = np.clip(a + bias, -1.0, 1.0)
        if noise > 0:
            a = np.clip(a + rng.normal(0.0, noise, size=a.shape), -1.0, 1.0)
        states.append(np.asarray(obs, dtype=np.float32))
        actions.append(a.astype(np.float32))
        if frame is not None:
            frames.append(frame)
        obs, reward, _, truncated, info = env.step(a)
        success = success or info.get("success", 0.0) > 0.5
        rewards.append(float(reward))
        successes.append(bool(info.get("success", 0.0) > 0.5))
        if success:
            after += 1
            if after > tail:
                break
        if truncated:
            break
    return {
        "states": np.stack(states),
        "actions": np.stack(actions),
        "frames": np.stack(frames) if frames else None,
        "rewards": np.asarray(rewards, np.float32),
        "successes": np.asarray(successes, bool),
        "success": success,
    }


def biased(rng, size: float) -> np.ndarray:
    """A constant push of `size` on the hand in a random direction; the grip is left alone."""
    u = rng.normal(size=3)
    return np.concatenate([size * u / np.linalg.norm(u), [0.0]]).astype(np.float32)


def collect(args) -> int:
    tasks = [t for t in args.tasks.split(",") if t]
    noise_levels = [float(x) for x in args.noise.split(",") if x]
    bias_levels = [float(x) for x in args.bias.split(",") if x]
    policy = connect(args.host, args.policy_port, args.api_key, args.camera) if args.policy_port else None
    rng = np.random.default_rng(args.seed)
    # The policy's noise has a stream of its own, so the experts' episodes are the same with
    # or without its rollouts.
    policy_rng = np.random.default_rng([args.seed, 1])
    out = Path(args.out)
    staging = out.parent / f".{out.name}.episodes-{os.getpid()}"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    meta, t0 = [], time.time()
    for env_name in tasks:
        env, placements = make_env(env_name, args.seed)
        camera = camera_of(env, args)
        expert = expert_for(env_name)
        # (what runs, noise, bias size, how many): the expert at each noise level, then biased,
        # then the served policy; each goes on through the placements, up to 25 distinct ones.
        kinds = [("expert", noise, 0.0, args.episodes) for noise in noise_levels]
        kinds += [("expert", 0.0, size, args.episodes) for size in bias_levels]
        if policy is not None:
            kinds.append(("policy", args.policy_noise, 0.0, args.policy_episodes))
        n = 0
        for who, noise, size, count in kinds:
            ok = 0
            for _ in range(count):
                env.set_task(placements[COLLECT_PLACEMENTS[n % len(COLLECT_PLACEMENTS)]])
                n += 1
                if who == "policy":
                    act = policy.actor(env_name)
                else:
                    act = lambda obs, look, step: expert.get_action(obs)  # noqa: E731
                bias = biased(rng, size) if size > 0 else None
                stream = policy_rng if who == "policy" else rng
                ep = rollout(env, act, camera, stream, noise, args.max_steps, args.tail, bias)
                ok += ep["success"]
                i = len(meta)
                np.savez(staging / f"{i:05d}.npz", **{k: v for k, v in ep.items() if k != "success" and v is not None})
                meta.append(
                    {"env": env_name, "task": instruction(env_name), "policy": who == "policy",
                     "noise": noise, "bias": size, "success": bool(ep["success"])}
                )
            label = f"{who} noise {noise:<4}" + (f" bias {size}" if size > 0 else "")
            print(f"{env_name:24s} {label:24s} success {ok}/{count}", flush=True)
        if camera is not None:
            camera.close()
    (staging / "episodes.json").write_text(
        json.dumps({"episodes": meta, "camera": None if args.camera == "none" else args.camera, "size": args.size, "seed": args.seed})
    )
    write = [args.writer_python, os.path.abspath(__file__), "write", "--episodes", str(staging), "--out", str(out)]
    rc = subprocess.call(write)
    shutil.rmtree(staging, ignore_errors=True)
    if rc != 0:
        print(f"`{' '.join(write)}` failed (exit {rc})", file=sys.stderr)
        return rc
    print(f"wrote {out}: {len(meta)} episodes in {time.time() - t0:.0f} s", flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# write (under a Python with lerobot)


def source_of(m: dict) -> str:
    """reinbot's data-source label of a staged episode."""
    if m.get("policy"):
        return "rollout"
    if not m["success"]:
        return "failed"
    return "expert" if m["noise"] == 0 and m.get("bias", 0) == 0 else "noisy"


def write(args) -> int:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as e:
        print(f"`bridge.py write` needs lerobot 0.6.1 ({e}); pass --writer-python a Python that has it", file=sys.stderr)
        return 2
    staging, out = Path(args.episodes), Path(args.out)
    spec = json.loads((staging / "episodes.json").read_text())
    camera, size = spec["camera"], spec["size"]
    features = {
        "observation.state": {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    image_key = f"observation.images.{camera}"
    if camera:
        features[image_key] = {"dtype": "video", "shape": (size, size, 3), "names": ["height", "width", "channels"]}
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    ds = LeRobotDataset.create(
        repo_id="local/metaworld", fps=FPS, features=features, root=tmp, robot_type="sawyer", use_videos=bool(camera)
    )
    for i, m in enumerate(spec["episodes"]):
        ep = np.load(staging / f"{i:05d}.npz")
        for t in range(len(ep["actions"])):
            frame = {
                "observation.state": ep["states"][t],
                "action": ep["actions"][t],
                "next.reward": ep["rewards"][t : t + 1],
                "next.success": ep["successes"][t : t + 1],
                "task": m["task"],
            }
            if camera:
                frame[image_key] = ep["frames"][t]
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    # reinbot's optional per-episode record of where each episode came from (LeRobot readers
    # ignore it; `reinbot dataset info` and the reward plots show it).
    sources = [
        {
            "episode_index": i,
            "source": source_of(m),
            "sim_task": m["env"],
            "noise": m["noise"],
            "success": m["success"],
            "subgoals": [],
        }
        for i, m in enumerate(spec["episodes"])
    ]
    (tmp / "meta/reinbot.json").write_text(json.dumps({"episodes": sources, "seed": spec["seed"]}))
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old)
    else:
        tmp.rename(out)
    return 0


# --------------------------------------------------------------------------------------------
# evaluate


class Policy:
    """A policy served by `reinbot serve`, over the openpi protocol."""

    def __init__(self, client, meta: dict):
        self.client = client
        self.image_keys = meta.get("image_keys") or []
        self.state_key, self.prompt_key = meta["state_key"], meta["prompt_key"]

    def actor(self, env_name: str, replan: int = 1):
        """`act(obs, look, step)` for one episode, `look()` giving the camera's frame: asks again
        every `replan` actions and sends `"reset": true` at step 0."""
        plan = []

        def act(obs, look, step):
            if step == 0:
                plan.clear()
            if not plan:
                request = {self.state_key: np.asarray(obs, np.float32), self.prompt_key: instruction(env_name), "reset": step == 0}
                if self.image_keys:
                    request[self.image_keys[0]] = look()
                plan.extend(self.client.infer(request)["actions"][: max(1, replan)])
            return np.asarray(plan.pop(0), np.float32)

        return act


def connect(host: str, port: int, api_key, camera: str) -> Policy:
    from openpi_client import websocket_client_policy

    client = websocket_client_policy.WebsocketClientPolicy(host=host, port=port, api_key=api_key)
    meta = client.get_server_metadata()
    image_keys = meta.get("image_keys") or []
    if len(image_keys) > 1 or (image_keys and camera == "none"):
        sys.exit(f"the served policy wants cameras {image_keys}; this bridge sends one (--camera)")
    if not image_keys and camera != "none":
        sys.exit(f"the served policy takes no camera: pass --camera none (not {camera})")
    return Policy(client, meta)


def evaluate(args) -> int:
    policy = connect(args.host, args.port, args.api_key, args.camera)
    tasks = [t for t in args.tasks.split(",") if t]
    results = {}
    t0 = time.time()
    for env_name in tasks:
        env, placements = make_env(env_name, args.seed)
        camera = camera_of(env, args)
        successes, lengths = 0, []
        for k in range(args.episodes):
            env.set_task(placements[EVAL_PLACEMENTS[k % len(EVAL_PLACEMENTS)]])
            obs, _ = env.reset()
            act, success, step = policy.actor(env_name, args.replan), False, 0
            for step in range(args.max_steps):
                look = camera.frame if camera is not None else lambda: None
                obs, _, _, truncated, info = env.step(np.clip(act(obs, look, step), -1.0, 1.0))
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
        if camera is not None:
            camera.close()
    mean = float(np.mean([r["success_rate"] for r in results.values()]))
    report = {"tasks": results, "mean_success_rate": mean, "seconds": time.time() - t0, "seed": args.seed}
    print(json.dumps(report))
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2))
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="write a mixed-quality LeRobot v3 dataset with lerobot's writer")
    c.add_argument("--out", required=True)
    c.add_argument("--writer-python", default=sys.executable, help="a Python with lerobot 0.6.1 [default: this one]")
    c.add_argument("--tasks", default=DEFAULT_TASKS, help="comma-separated Meta-World v3 env names")
    c.add_argument("--episodes", type=int, default=10, help="episodes per task and noise or bias level")
    c.add_argument("--noise", default="0,0.1,0.3", help="action-noise std levels, comma-separated")
    c.add_argument("--max-steps", type=int, default=200)
    c.add_argument("--tail", type=int, default=10, help="steps recorded after success")
    c.add_argument("--bias", default="", help="sizes of a constant push on the hand, comma-separated (biased experts)")
    c.add_argument("--policy-port", type=int, default=None, help="also record rollouts of the policy served here")
    c.add_argument("--policy-episodes", type=int, default=10, help="rollouts per task of that policy")
    c.add_argument("--policy-noise", type=float, default=0.0, help="action-noise std on those rollouts")
    c.add_argument("--seed", type=int, default=0)
    w = sub.add_parser("write", help="(run by collect) write staged episodes with lerobot's writer")
    w.add_argument("--episodes", required=True)
    w.add_argument("--out", required=True)
    e = sub.add_parser("evaluate", help="success rates of a policy served by `reinbot serve`")
    e.add_argument("--port", type=int, default=8000)
    e.add_argument("--tasks", default=DEFAULT_TASKS)
    e.add_argument("--episodes", type=int, default=10, help="episodes per task")
    e.add_argument("--max-steps", type=int, default=200)
    e.add_argument("--replan", type=int, default=1, help="actions of each chunk executed before asking again")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--out", default=None, help="also write the report here (JSON)")
    for q in (c, e):
        q.add_argument("--host", default="localhost", help="where the served policy runs")
        q.add_argument("--api-key", default=None)
        q.add_argument("--camera", default="corner", help="a Meta-World camera name, or none [default: corner]")
        q.add_argument("--size", type=int, default=84, help="frame height and width [default: 84]")
    a = p.parse_args()
    return {"collect": collect, "write": write, "evaluate": evaluate}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
