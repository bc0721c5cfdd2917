"""Makes a small random ViT-MAE with `transformers`, saves it as `save_pretrained` does, and
writes what `ViTMAEModel` computes on seeded frames, for reinbot's loader to match.

    python vit_mae_peer.py OUT_DIR [--hidden 48 --layers 3 --image 48 --patch 8]

OUT_DIR/model: config.json, model.safetensors, preprocessor_config.json (ViTImageProcessor);
OUT_DIR/frame-N.png; OUT_DIR/expected.json: per frame the last hidden state [1 + patches][hidden]
with every patch kept in order (mask_ratio 0, noise = arange).
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from transformers import ViTImageProcessor, ViTMAEConfig, ViTMAEModel


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    # The test's default is not a square patch count of the base model's: 48 / 8 = 6 × 6.
    parser.add_argument("--hidden", type=int, default=48)
    parser.add_argument("--layers", type=int, default=3)
    parser.add_argument("--image", type=int, default=48)
    parser.add_argument("--patch", type=int, default=8)
    args = parser.parse_args()
    out = Path(args.out)
    (out / "model").mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    side, patch = args.image, args.patch
    cfg = ViTMAEConfig(
        hidden_size=args.hidden,
        num_hidden_layers=args.layers,
        num_attention_heads=4,
        intermediate_size=2 * args.hidden,
        image_size=side,
        patch_size=patch,
        mask_ratio=0.0,
    )
    model = ViTMAEModel(cfg).eval()
    # Random init leaves LayerNorms at identity and biases at zero: perturb them so a loader
    # that skipped one would differ.
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("bias") or "layernorm" in name:
                p.add_(0.1 * torch.randn_like(p))
    model.save_pretrained(out / "model")
    proc = ViTImageProcessor(
        size={"height": side, "width": side},
        image_mean=[0.485, 0.456, 0.406],
        image_std=[0.229, 0.224, 0.225],
    )
    proc.save_pretrained(out / "model")
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, size=(side, side, 3), dtype=np.uint8) for _ in range(2)]
    expected = []
    for i, f in enumerate(frames):
        path = out / f"frame-{i}.png"
        Image.fromarray(f).save(path)
        pixels = proc(Image.open(path), return_tensors="pt").pixel_values
        patches = (side // patch) ** 2
        noise = torch.arange(patches, dtype=torch.float32).unsqueeze(0)
        with torch.no_grad():
            hidden = model(pixel_values=pixels, noise=noise).last_hidden_state[0]
        expected.append({"image": str(path), "tokens": hidden.tolist()})
    (out / "expected.json").write_text(json.dumps(expected))
    return 0


if __name__ == "__main__":
    sys.exit(main())
