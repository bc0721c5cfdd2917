"""Talks to `reinbot serve` with the real openpi client (PyPI `openpi-client`).

    python clients/openpi_check.py --port 8000 [--api-key KEY] [--requests 5] [--image-size H,W]

Sends random observations as a robot would: a state of the server's `state_dim` values and
frames at the sizes in its metadata (or at --image-size, e.g. the camera's own, which the
server fits). Prints the server metadata, the shape of each action chunk and the last chunk as
one JSON line; exits 1 when a response lacks a well-formed `actions` array.
"""
import argparse
import json
import sys

import numpy as np
from openpi_client import websocket_client_policy


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--host", default="localhost")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--api-key", default=None)
    p.add_argument("--requests", type=int, default=5)
    p.add_argument("--image-size", default=None, help="H,W of the frames sent [default: the server's sizes]")
    a = p.parse_args()
    policy = websocket_client_policy.WebsocketClientPolicy(host=a.host, port=a.port, api_key=a.api_key)
    meta = policy.get_server_metadata()
    sizes = meta["image_sizes"]
    if a.image_size:
        h, w = (int(x) for x in a.image_size.split(","))
        sizes = [[h, w, 3] for _ in sizes]
    keys = meta["image_keys"]
    shapes = []
    rng = np.random.default_rng(0)
    for i in range(a.requests):
        obs = {k: rng.integers(0, 256, size=tuple(s), dtype=np.uint8) for k, s in zip(keys, sizes)}
        obs[meta["state_key"]] = rng.normal(size=(meta.get("state_dim", 12),)).astype(np.float32)
        obs[meta["prompt_key"]] = "open the drawer"
        out = policy.infer(obs)
        actions = out["actions"]
        if not isinstance(actions, np.ndarray) or actions.shape != (meta["action_horizon"], meta["action_dim"]):
            print(f"bad actions: {actions!r}", file=sys.stderr)
            return 1
        if not np.all(np.isfinite(actions)):
            print("non-finite actions", file=sys.stderr)
            return 1
        shapes.append(list(actions.shape))
    print(json.dumps({"metadata": meta, "shapes": shapes, "last_actions": actions.tolist(), "infer_ms": out.get("policy_timing", {}).get("infer_ms")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
