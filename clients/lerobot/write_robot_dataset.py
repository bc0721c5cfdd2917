"""Writes a small dataset of a robot unlike reinbot's simulator with lerobot's own writer.

    python write_robot_dataset.py OUT_DIR [--episodes 6] [--length 24]

Meta-World's conventions: a 39-value state (hand xyz, the gripper opening in 0..1, then object
values), actions [dx, dy, dz, grip] with a continuous grip where +1 closes, one 84x84 camera
named `corner` stored as AV1 video (lerobot encodes it with libsvtav1 itself), `next.reward`
and `next.success`. `LeRobotDataset.create` / `add_frame` / `save_episode` / `finalize`, as a
user's recording script calls them; the Hub is never contacted.

Needs lerobot 0.6.1 with its dataset extra (Python >= 3.12).
"""

import argparse
import os
import pathlib

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

import numpy as np  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402

SIZE = 84
STATE_NAMES = ["hand_x", "hand_y", "hand_z", "gripper_distance"] + [f"object_{i}" for i in range(35)]
ACTION_NAMES = ["dx", "dy", "dz", "grip"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=pathlib.Path)
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--length", type=int, default=24)
    a = ap.parse_args()
    features = {
        "observation.state": {"dtype": "float32", "shape": (39,), "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": (4,), "names": ACTION_NAMES},
        "observation.images.corner": {
            "dtype": "video",
            "shape": (SIZE, SIZE, 3),
            "names": ["height", "width", "channels"],
        },
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    ds = LeRobotDataset.create(
        repo_id="local/metaworld_like",
        fps=20,
        features=features,
        root=a.out,
        robot_type="sawyer",
        use_videos=True,
    )
    n = a.length
    for e in range(a.episodes):
        hand = np.array([0.1 * e, 0.0, 0.2], dtype=np.float32)
        opening = 1.0
        for t in range(n):
            grip = -1.0 if t < n // 2 else 0.7 - 0.05 * e
            delta = np.array([0.02, 0.01 * (e - 2.5), -0.005], dtype=np.float32)
            state = np.zeros(39, dtype=np.float32)
            state[:3] = hand
            state[3] = opening
            state[4:] = np.sin(np.arange(4, 39) * 0.1 + e)
            img = np.zeros((SIZE, SIZE, 3), dtype=np.uint8)
            px, py = int((hand[0] + 1.0) * 30.0), t * 3
            img[py : py + 8, px : px + 8] = [200, int(opening * 255), 40]
            ds.add_frame(
                {
                    "observation.state": state,
                    "action": np.array([*delta, grip], dtype=np.float32),
                    "observation.images.corner": img,
                    "next.reward": np.array([1.0 if t == n - 1 else 0.0], dtype=np.float32),
                    "next.success": np.array([t == n - 1 and e % 2 == 0]),
                    "task": "pick up the puck",
                }
            )
            hand = hand + delta
            opening = float(np.clip(opening - 0.3 * grip, 0.0, 1.0))
        ds.save_episode()
    ds.finalize()


if __name__ == "__main__":
    main()
