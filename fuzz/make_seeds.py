"""Writes the fuzz targets' seed corpora (fuzz/seeds/TARGET/) with the third-party tools that
make such files in the wild: numpy (`.npy`, `.npz`, CALVIN's pickled `auto_lang_ann.npy`),
Python's pickle, openpi-client's msgpack-numpy (requests), and the repository's own TOML and
the fixture dataset made by lerobot.

Run with a Python that has numpy and openpi-client, e.g. the venv the openpi test installs:
    target/openpi-venv/bin/python fuzz/make_seeds.py
The seeds are committed; rerunning rewrites them (numpy's bytes are stable across runs).
"""

import io
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
from openpi_client import msgpack_numpy

ROOT = Path(__file__).resolve().parent
REPO = ROOT.parent
SEEDS = ROOT / "seeds"


def put(target, name, data: bytes):
    d = SEEDS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def npy_bytes(arr, allow_pickle=False):
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


def calvin_annotations():
    # CALVIN's lang_annotations/auto_lang_ann.npy: a dict saved as a 0-d object array.
    ann = {
        "language": {
            "ann": ["open the drawer", "push the sliding door to the left"],
            "task": ["open_drawer", "move_slider_left"],
            "emb": np.zeros((2, 1, 4), dtype=np.float32),
        },
        "info": {"episodes": [], "indx": [(0, 64), (65, 120)]},
    }
    return npy_bytes(np.array(ann, dtype=object), allow_pickle=True)


def main():
    if SEEDS.exists():
        shutil.rmtree(SEEDS)
    rng = np.random.default_rng(0)

    put("npy", "f8_2x3", npy_bytes(np.arange(6, dtype=np.float64).reshape(2, 3)))
    put("npy", "f4_vec", npy_bytes(np.linspace(0, 1, 5, dtype=np.float32)))
    put("npy", "u1_image", npy_bytes(rng.integers(0, 255, (4, 4, 3), dtype=np.uint8)))
    put("npy", "i8_pairs", npy_bytes(np.array([[0, 63], [64, 120]], dtype=np.int64)))
    put("npy", "i4_scalar", npy_bytes(np.int32(7)))
    put("npy", "b1", npy_bytes(np.array([True, False])))
    put("npy", "auto_lang_ann", calvin_annotations())

    frame = io.BytesIO()
    np.savez_compressed(
        frame,
        rgb_static=rng.integers(0, 255, (8, 8, 3), dtype=np.uint8),
        robot_obs=rng.standard_normal(15),
    )
    put("npz", "calvin_frame_compressed", frame.getvalue())
    plain = io.BytesIO()
    np.savez(plain, rgb_static=np.zeros((2, 2, 3), np.uint8), robot_obs=np.ones(15))
    put("npz", "calvin_frame", plain.getvalue())

    for proto in (2, 4):
        put("pickle", f"annotations_p{proto}", pickle.dumps(
            {"language": {"ann": ["open the drawer"], "task": ["open_drawer"]},
             "info": {"indx": [(0, 64)]}}, protocol=proto))
        put("pickle", f"nested_p{proto}", pickle.dumps(
            [1, -2, 3.5, "x", b"y", (None, True), {"k": [[], {}]}], protocol=proto))

    image = rng.integers(0, 255, (16, 16, 3), dtype=np.uint8)
    state = rng.standard_normal(15).astype(np.float32)
    reqs = {
        "hwc_u8": {"observation/image": image, "observation/wrist_image": image,
                   "observation/state": state, "prompt": "open the drawer"},
        "chw_f32": {"observation/image": image.transpose(2, 0, 1).astype(np.float32) / 255,
                    "observation/wrist_image": image.transpose(2, 0, 1).astype(np.float32) / 255,
                    "observation/state": state.astype(np.float64), "prompt": "push the button",
                    "reset": True},
        "no_prompt": {"observation/image": image, "observation/wrist_image": image,
                      "observation/state": state},
    }
    for name, r in reqs.items():
        put("request", name, msgpack_numpy.packb(r))

    for path in sorted((REPO / "recipes").glob("*.toml")):
        put("config", f"recipe_{path.stem}", b"\x00" + path.read_bytes())
    # A run config and a model config.json as `reinbot train` wrote them (tiny preset).
    put("config", "train_config", b"\x01" + (ROOT / "train_config.toml").read_bytes())
    model = ROOT / "model_config.json"
    put("config", "model_config", b"\x02" + model.read_bytes())

    fixture = REPO / "crates/reinbot-data/tests/data/lerobot_v3_images"
    files = ["meta/info.json", "meta/stats.json", "meta/tasks.parquet",
             "meta/episodes/chunk-000/file-000.parquet", "data/chunk-000/file-000.parquet"]
    for i, f in enumerate(files):
        put("lerobot", f.replace("/", "_"), bytes([i]) + (fixture / f).read_bytes())

    put("checkpoint", "config", b"\x01" + model.read_bytes())


if __name__ == "__main__":
    main()
