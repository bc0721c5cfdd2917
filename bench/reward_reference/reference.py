"""The reward pass's image metrics as a Python user computes them: scikit-image's SSIM and
MSE, OpenCV's ORB with a cross-checked Hamming matcher, on the frames and sub-goal pairs of a
rewarded reinbot dataset (LeRobot v3, PNG frames in parquet).

Per frame t and camera, as `reinbot reward` does: MSE and SSIM against the frame of t's
sub-goal, ORB keypoints and descriptors of t matched against the sub-goal's (described once per
segment, as reinbot does). Decoding is done before the clock starts, on both sides.

    python reference.py DATASET --episodes 40 [--json]

prints frames, seconds and frames/s on one thread (OpenCV and BLAS limited to one).
"""

import argparse
import glob
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from skimage.metrics import mean_squared_error, structural_similarity  # noqa: E402

IMAGE_PREFIX = "observation.images."
SEGMENT = "reward.subgoal_index"  # 1-based segment of each step
IS_SUBGOAL = "reward.is_subgoal"


def load_episodes(root, max_episodes):
    files = sorted(glob.glob(os.path.join(root, "data", "*", "*.parquet")))
    if not files:
        sys.exit(f"{root}: no data/*/*.parquet (a LeRobot v3 dataset written by reinbot)")
    tables = [pq.read_table(f) for f in files]
    names = tables[0].column_names
    if SEGMENT not in names:
        sys.exit(f"{root}: no column {SEGMENT}; run `reinbot reward {root}` first")
    cameras = sorted(n for n in names if n.startswith(IMAGE_PREFIX))
    if not cameras:
        sys.exit(f"{root}: no camera columns ({IMAGE_PREFIX}*)")
    episodes = {}
    for table in tables:
        cols = table.select(["episode_index", SEGMENT, IS_SUBGOAL] + cameras).to_pydict()
        for i, ep in enumerate(cols["episode_index"]):
            if ep not in episodes and len(episodes) >= max_episodes:
                continue
            e = episodes.setdefault(ep, {"segment": [], "is_subgoal": [], "frames": {c: [] for c in cameras}})
            e["segment"].append(cols[SEGMENT][i])
            e["is_subgoal"].append(cols[IS_SUBGOAL][i])
            for c in cameras:
                png = np.frombuffer(cols[c][i]["bytes"], dtype=np.uint8)
                e["frames"][c].append(cv2.cvtColor(cv2.imdecode(png, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB))
    return [episodes[k] for k in sorted(episodes)], cameras


def orb():
    return cv2.ORB_create(nfeatures=500, scaleFactor=1.2, nlevels=8, edgeThreshold=15,
                          patchSize=15, fastThreshold=20)


def metrics(episodes, cameras):
    detector, matcher = orb(), cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    out = []
    for e in episodes:
        subgoals = [t for t, s in enumerate(e["is_subgoal"]) if s]
        for c in cameras:
            frames = e["frames"][c]
            goal = {}
            for g in subgoals:
                kp, d = detector.detectAndCompute(cv2.cvtColor(frames[g], cv2.COLOR_RGB2GRAY), None)
                goal[g] = (len(kp), d)
            for t, seg in enumerate(e["segment"]):
                g = subgoals[seg - 1]  # the column is 1-based
                o, o_star = frames[t].astype(np.float64) / 255.0, frames[g].astype(np.float64) / 255.0
                m = mean_squared_error(o, o_star)
                s = structural_similarity(o, o_star, data_range=1.0, gaussian_weights=True,
                                          sigma=1.5, use_sample_covariance=False, channel_axis=-1)
                if t == g:
                    ratio = 1.0
                else:
                    kp, d = detector.detectAndCompute(cv2.cvtColor(frames[t], cv2.COLOR_RGB2GRAY), None)
                    gk, gd = goal[g]
                    n = len(matcher.match(d, gd)) if d is not None and gd is not None else 0
                    ratio = n / max(1, min(len(kp), gk))
                out.append((m, s, ratio))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--repeats", type=int, default=1, help="time the pass this many times, keep the fastest")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    cv2.setNumThreads(1)
    episodes, cameras = load_episodes(a.dataset, a.episodes)
    frames = sum(len(e["segment"]) for e in episodes)
    best, values = float("inf"), []
    for _ in range(a.repeats):
        start = time.perf_counter()
        values = metrics(episodes, cameras)
        best = min(best, time.perf_counter() - start)
    v = np.array(values)
    result = {
        "frames": frames, "cameras": len(cameras), "episodes": len(episodes), "seconds": best,
        "frames_per_s": frames / best,
        "mean_mse": float(v[:, 0].mean()), "mean_ssim": float(v[:, 1].mean()), "mean_orb": float(v[:, 2].mean()),
        "versions": {"scikit-image": __import__("skimage").__version__, "opencv": cv2.__version__,
                     "numpy": np.__version__},
    }
    if a.json:
        print(json.dumps(result))
    else:
        print(f"{frames} frames x {len(cameras)} cameras in {best:.2f} s: {frames / best:.0f} frames/s on one thread")


if __name__ == "__main__":
    main()
