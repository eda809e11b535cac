"""A perception team's own tooling, as the guide "Evaluate your segmenter" uses it: a small network
with RUGD's 25 ids (void + 24 classes), trained with plain torch on simulator frames written in RUGD's
layout (``offroad-sim dataset --layout rugd``), exported to ONNX.

Nothing here uses offroad-sim's own training; it reads the RUGD folders as any RUGD tool would.

    python examples/evaluate_your_segmenter/train_rugd.py --data rugd_sim --out rugd_net --steps 300
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from torch import nn

NUM_RUGD = 25  # RUGD ids 0 (void) .. 24
MEAN, STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)  # ImageNet statistics, as RUGD models use


def rugd_colormap(root: Path) -> np.ndarray:
    """(25, 3) RGB colour of each RUGD id, from RUGD_annotation-colormap.txt."""
    rows = [
        line.split()
        for line in (root / "RUGD_annotations" / "RUGD_annotation-colormap.txt").read_text().splitlines()
    ]
    return np.array([[int(v) for v in r[2:5]] for r in sorted(rows, key=lambda r: int(r[0]))], np.uint8)


def load_scenes(root: Path, split: str) -> tuple[np.ndarray, np.ndarray]:
    """Frames (N, H, W, 3) uint8 and RUGD ids (N, H, W) of the scenes whose name starts with ``split``."""
    colours = rugd_colormap(root)
    code = colours.astype(np.int64) @ np.array([65536, 256, 1])
    lut = {int(c): i for i, c in enumerate(code)}
    frames, labels = [], []
    for scene in sorted((root / "RUGD_frames-with-annotations").iterdir()):
        if not scene.name.startswith(split + "-"):
            continue
        for png in sorted(scene.glob("*.png")):
            frames.append(np.asarray(Image.open(png).convert("RGB")))
            rgb = np.asarray(Image.open(root / "RUGD_annotations" / scene.name / png.name).convert("RGB"))
            packed = rgb.astype(np.int64) @ np.array([65536, 256, 1])
            labels.append(np.vectorize(lambda c: lut.get(int(c), 0), otypes=[np.uint8])(packed))
    return np.stack(frames), np.stack(labels)


class SmallNet(nn.Module):
    """Four 3 x 3 convolutions at half resolution and a 1 x 1 classifier; logits at the input size."""

    def __init__(self, width: int = 24) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(3, width, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=1), nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=2, dilation=2), nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=4, dilation=4), nn.ReLU(),
            nn.Conv2d(width, NUM_RUGD, 1),
        )  # fmt: skip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nn.functional.interpolate(
            self.body(x), size=x.shape[-2:], mode="bilinear", align_corners=False
        )


def normalise(frames: np.ndarray) -> torch.Tensor:
    x = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255.0
    return (x - torch.tensor(MEAN).view(1, 3, 1, 1)) / torch.tensor(STD).view(1, 3, 1, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="a data set in RUGD's layout")
    ap.add_argument("--out", required=True, help="folder for model.onnx and train.json")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    root, out = Path(args.data), Path(args.out)
    frames, labels = load_scenes(root, "train")
    test_frames, test_labels = load_scenes(root, "test")
    net, rng = SmallNet(), np.random.default_rng(args.seed)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    start = time.perf_counter()
    for step in range(args.steps):
        idx = rng.integers(0, len(frames), 8)
        loss = nn.functional.cross_entropy(net(normalise(frames[idx])), torch.from_numpy(labels[idx]).long())
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 100 == 0 or step == args.steps - 1:
            print(f"step {step:4d}  loss {loss.item():.3f}", flush=True)
    net.eval()
    with torch.no_grad():
        pred = net(normalise(test_frames)).argmax(1).numpy()
    accuracy = float((pred == test_labels).mean())
    out.mkdir(parents=True, exist_ok=True)
    h, w = frames.shape[1:3]
    torch.onnx.export(net, torch.zeros(1, 3, h, w), out / "model.onnx", input_names=["image"],
                      output_names=["logits"], opset_version=17, dynamo=False)  # fmt: skip
    meta = {"steps": args.steps, "train_frames": len(frames), "test_frames": len(test_frames),
            "test_pixel_accuracy": accuracy, "wall_s": time.perf_counter() - start}  # fmt: skip
    (out / "train.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(f"test pixel accuracy {accuracy:.3f} on {len(test_frames)} frames; wrote {out / 'model.onnx'}")


if __name__ == "__main__":
    main()
