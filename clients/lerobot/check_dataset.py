"""Loads datasets that reinbot wrote with lerobot itself and compares their cameras.

    python check_dataset.py PNG_DATASET VIDEO_DATASET [--backend pyav|torchcodec]

Both datasets must hold the same episodes (e.g. `reinbot collect --out A` and `reinbot dataset
convert A --video --out B`). lerobot's `LeRobotDataset` opens each from its local root (no hub),
every frame is read through `__getitem__` (which checks the video timestamps against the
episodes table, tolerance 1e-4 s), and the decoded video frames are compared with the PNG
frames. Prints one JSON object: episodes, frames, cameras, the decode error (max and mean of
|video - png| in 0..255 levels) and the bytes on disk of each dataset.

Needs lerobot 0.6.1 with its dataset extra (Python >= 3.12):
    python3.12 -m venv .venv && .venv/bin/pip install "lerobot[dataset]==0.6.1"
"""

import argparse
import json
import pathlib

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def size(root: pathlib.Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("png", type=pathlib.Path)
    ap.add_argument("video", type=pathlib.Path)
    ap.add_argument("--backend", default="pyav")
    args = ap.parse_args()
    png = LeRobotDataset("reinbot/png", root=args.png)
    video = LeRobotDataset("reinbot/video", root=args.video, video_backend=args.backend)
    assert png.num_episodes == video.num_episodes, (png.num_episodes, video.num_episodes)
    assert png.num_frames == video.num_frames, (png.num_frames, video.num_frames)
    cameras = list(video.meta.video_keys)
    assert cameras and not png.meta.video_keys, (cameras, png.meta.video_keys)
    worst, total, count = 0.0, 0.0, 0
    for i in range(len(video)):
        a, b = png[i], video[i]
        assert a["episode_index"] == b["episode_index"] and a["frame_index"] == b["frame_index"]
        assert torch.equal(a["observation.state"], b["observation.state"])
        for key in cameras:
            diff = (a[key] - b[key]).abs() * 255.0
            worst = max(worst, diff.max().item())
            total += diff.sum().item()
            count += diff.numel()
    print(
        json.dumps(
            {
                "lerobot_episodes": video.num_episodes,
                "lerobot_frames": video.num_frames,
                "cameras": cameras,
                "codec": [video.meta.features[k]["info"]["video.codec"] for k in cameras],
                "backend": args.backend,
                "max_error": round(worst, 2),
                "mean_error": round(total / count, 3),
                "png_bytes": size(args.png),
                "video_bytes": size(args.video),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
