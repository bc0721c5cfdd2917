"""Makes a small random CLIP text tower with `transformers`: a byte-level BPE vocabulary learned
here from a few instructions (vocab.json + merges.txt, laid out as OpenAI's), saved as
`save_pretrained` does, and writes the tokens and features `CLIPTextModelWithProjection` gives.

    python clip_text_peer.py OUT_DIR

OUT_DIR/model: config.json, model.safetensors, vocab.json, merges.txt (and the tokenizer's own
files); OUT_DIR/expected.json: per sentence the token ids, the last hidden state and the
projected EOS feature (`text_embeds`).
"""

import collections
import json
import sys
from pathlib import Path

import torch
from transformers import CLIPTextConfig, CLIPTextModelWithProjection, CLIPTokenizer

CORPUS = [
    "open the drawer",
    "close the drawer",
    "push the sliding door to the left",
    "turn on the led light",
    "lift the red block from the table",
    "rotate the blue block to the right",
]

SENTENCES = [
    "open the drawer",
    "Push the  sliding door to the LEFT!",
    "stack 2 blocks, then it's done",
    "",
    "cafe\u0301 au lait, déjà vu",  # decomposed é: NFC composes it first
    "<|endoftext|> ends it early",
]


def bytes_to_unicode():
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, map(chr, cs)))


def learn_merges(corpus, count):
    byte_char = bytes_to_unicode()
    words = collections.Counter()
    for line in corpus:
        for w in line.split():
            chars = [byte_char[b] for b in w.encode()]
            words[tuple(chars[:-1] + [chars[-1] + "</w>"])] += 1
    merges = []
    for _ in range(count):
        pairs = collections.Counter()
        for w, c in words.items():
            for a, b in zip(w, w[1:]):
                pairs[(a, b)] += c
        if not pairs:
            break
        best = max(pairs, key=lambda p: (pairs[p], p))
        merges.append(best)
        merged = collections.Counter()
        for w, c in words.items():
            out, i = [], 0
            while i < len(w):
                if i + 1 < len(w) and (w[i], w[i + 1]) == best:
                    out.append(w[i] + w[i + 1])
                    i += 2
                else:
                    out.append(w[i])
                    i += 1
            merged[tuple(out)] += c
        words = merged
    return merges


def main() -> int:
    out = Path(sys.argv[1])
    model_dir = out / "model"
    model_dir.mkdir(parents=True, exist_ok=True)
    chars = list(bytes_to_unicode().values())
    merges = learn_merges(CORPUS, 40)
    vocab = chars + [c + "</w>" for c in chars] + ["".join(m) for m in merges]
    vocab += ["<|startoftext|>", "<|endoftext|>"]
    ids = {t: i for i, t in enumerate(vocab)}
    (model_dir / "vocab.json").write_text(json.dumps(ids))
    (model_dir / "merges.txt").write_text("#version: 0.2\n" + "".join(f"{a} {b}\n" for a, b in merges))
    tokenizer = CLIPTokenizer.from_pretrained(model_dir)

    torch.manual_seed(0)
    cfg = CLIPTextConfig(
        vocab_size=len(vocab),
        hidden_size=32,
        intermediate_size=64,
        num_hidden_layers=2,
        num_attention_heads=4,
        max_position_embeddings=77,
        projection_dim=24,
        hidden_act="quick_gelu",
        bos_token_id=ids["<|startoftext|>"],
        eos_token_id=ids["<|endoftext|>"],
        pad_token_id=ids["<|endoftext|>"],
    )
    model = CLIPTextModelWithProjection(cfg).eval()
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("bias") or "layer_norm" in name:
                p.add_(0.1 * torch.randn_like(p))
    model.save_pretrained(model_dir)
    tokenizer.save_pretrained(model_dir)

    expected = []
    for s in SENTENCES:
        enc = tokenizer(s, return_tensors="pt")
        with torch.no_grad():
            o = model(input_ids=enc.input_ids)
        expected.append(
            {
                "text": s,
                "ids": enc.input_ids[0].tolist(),
                "hidden": o.last_hidden_state[0].tolist(),
                "embedding": o.text_embeds[0].tolist(),
            }
        )
    (out / "expected.json").write_text(json.dumps(expected))
    return 0


if __name__ == "__main__":
    sys.exit(main())
