"""Trains one segmentation network of Table 2 on CPU and exports it to ONNX.

  /work/torchvenv/bin/python tools/train/train.py --data DATA --arch lightweight --input dehaze \
      --minutes 30 --out models/lightweight.onnx

DATA is the folder tools/train/make_dataset.sh writes. Training mixes simulator views (seeds
1000..) with the real angiograms 1-30 (31-40 are the fixed validation split, never trained on):
phase 1 on 48x48 patches (batch 32, as paper A), phase 2 on whole 256x256 views (batch 4), each
for half the time budget. Loss: binary cross-entropy plus soft Dice. Adam. Augmentation: flips,
quarter turns, gain and gamma, Gaussian noise. Every random choice comes from --seed.

The exported network takes `input` (1, 1, H, W), the enhanced view in [0, 1] with vessels
bright, H and W multiples of 16, and returns `logits` of the same shape (vessel where > 0).
"""

import argparse
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

sys.path.insert(0, os.path.dirname(__file__))
import models  # noqa: E402

SIZE = 256
PATCH = 48
REAL_TRAIN = range(1, 31)
REAL_VAL = range(31, 41)


def load_gray(path):
    return np.asarray(Image.open(path).convert("L"), dtype=np.uint8)


def load_mask(path, size=SIZE):
    m = Image.open(path).convert("L")
    if m.size != (size, size):
        # Area-weighted resampling of the 0/255 mask, then half coverage.
        m = m.resize((size, size), Image.BILINEAR)
    return (np.asarray(m, dtype=np.uint8) >= 128).astype(np.uint8)


def load_sim(folder, variant):
    xs, ys = [], []
    for case in sorted(os.listdir(folder)):
        d = os.path.join(folder, case)
        for v in "ab":
            p = os.path.join(d, f"{variant}_{v}.png")
            if os.path.exists(p):
                xs.append(load_gray(p))
                ys.append(load_mask(os.path.join(d, f"mask_{v}.png")))
    return np.stack(xs), np.stack(ys)


def load_real(folder, variant, ids):
    xs, ys = [], []
    for n in ids:
        p = os.path.join(folder, f"{variant}_{n}.png")
        if os.path.exists(p):
            xs.append(load_gray(p))
            ys.append(load_mask(os.path.join(folder, f"gt_{n}.png")))
    if not xs:
        return np.zeros((0, SIZE, SIZE), np.uint8), np.zeros((0, SIZE, SIZE), np.uint8)
    return np.stack(xs), np.stack(ys)


def augment(x, y, rng):
    """x, y: (B, 1, h, w) float tensors."""
    if rng.random() < 0.5:
        x, y = x.flip(-1), y.flip(-1)
    if rng.random() < 0.5:
        x, y = x.flip(-2), y.flip(-2)
    k = int(rng.integers(4))
    x, y = torch.rot90(x, k, (-2, -1)), torch.rot90(y, k, (-2, -1))
    b = x.shape[0]
    gain = torch.from_numpy(rng.uniform(0.7, 1.3, (b, 1, 1, 1)).astype(np.float32))
    gamma = torch.from_numpy(rng.uniform(0.7, 1.4, (b, 1, 1, 1)).astype(np.float32))
    noise = torch.from_numpy(rng.normal(0, 1, x.shape).astype(np.float32))
    sigma = torch.from_numpy(rng.uniform(0.0, 0.03, (b, 1, 1, 1)).astype(np.float32))
    x = (x.clamp(0, 1) ** gamma * gain + noise * sigma).clamp(0, 1)
    return x.contiguous(), y.contiguous()


def batch(xs, ys, idx, rng, patch):
    """Crops `patch`-sized windows (whole views when None); half the windows centred on a vessel
    pixel so that thin vessels are seen often enough."""
    if patch is None:
        x, y = xs[idx], ys[idx]
    else:
        xb, yb = [], []
        for i in idx:
            m = ys[i]
            if rng.random() < 0.5 and m.any():
                r, c = np.nonzero(m)
                j = int(rng.integers(len(r)))
                r0 = int(np.clip(r[j] - patch // 2, 0, SIZE - patch))
                c0 = int(np.clip(c[j] - patch // 2, 0, SIZE - patch))
            else:
                r0, c0 = (int(v) for v in rng.integers(0, SIZE - patch + 1, 2))
            xb.append(xs[i, r0 : r0 + patch, c0 : c0 + patch])
            yb.append(m[r0 : r0 + patch, c0 : c0 + patch])
        x, y = np.stack(xb), np.stack(yb)
    x = torch.from_numpy(x.astype(np.float32) / 255.0)[:, None]
    y = torch.from_numpy(y.astype(np.float32))[:, None]
    return augment(x, y, rng)


def loss_fn(logits, y):
    bce = F.binary_cross_entropy_with_logits(logits, y)
    p = torch.sigmoid(logits)
    inter = (p * y).sum()
    dice = 1 - (2 * inter + 1) / (p.sum() + y.sum() + 1)
    return bce + dice


@torch.no_grad()
def dice_of(net, xs, ys, bs=4):
    net.eval()
    tp = fp = fn = 0
    dices = []
    for i in range(0, len(xs), bs):
        x = torch.from_numpy(xs[i : i + bs].astype(np.float32) / 255.0)[:, None]
        pred = (net(x) > 0).numpy()[:, 0]
        t = ys[i : i + bs].astype(bool)
        for p_, t_ in zip(pred, t):
            a, b, c = (p_ & t_).sum(), (p_ & ~t_).sum(), (~p_ & t_).sum()
            dices.append(1.0 if 2 * a + b + c == 0 else 2 * a / (2 * a + b + c))
    net.train()
    return float(np.mean(dices)) if dices else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--arch", choices=sorted(models.ARCHS), default="lightweight")
    ap.add_argument("--input", choices=["dehaze", "plain"], default="dehaze")
    ap.add_argument("--minutes", type=float, default=30.0, help="wall-clock training budget")
    ap.add_argument("--patch-fraction", type=float, default=0.5,
                    help="share of the budget on 48x48 patches; the rest on whole views")
    ap.add_argument("--real-share", type=float, default=0.3,
                    help="share of each batch drawn from the real training angiograms")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (1: on a shared machine more threads only contend)")
    ap.add_argument("--init", help="start from this state dict (.pt)")
    ap.add_argument("--no-final-eval", action="store_true",
                    help="skip the closing Dice check (slow for the big baselines on a CPU; "
                         "vesselnav table2 measures every model anyway)")
    ap.add_argument("--out", required=True, help="ONNX file; the state dict goes next to it")
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    sx, sy = load_sim(os.path.join(args.data, "sim"), args.input)
    hx, hy = load_sim(os.path.join(args.data, "heldout"), args.input)
    real = os.path.join(args.data, "real")
    rx, ry = load_real(real, args.input, REAL_TRAIN)
    vx, vy = load_real(real, args.input, REAL_VAL)
    print(f"sim {len(sx)} views, held-out {len(hx)}, real train {len(rx)}, real val {len(vx)}",
          flush=True)

    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    net = models.build(args.arch)
    if args.init:
        net.load_state_dict(torch.load(args.init))
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    budget = args.minutes * 60.0
    t0 = time.time()
    step = 0
    log = []
    phase_end = budget * args.patch_fraction
    while True:
        el = time.time() - t0
        if el >= budget:
            break
        patch = PATCH if el < phase_end else None
        bs = 32 if patch else 4
        # Cosine decay of the learning rate over each phase.
        p0, p1 = (0.0, phase_end) if patch else (phase_end, budget)
        frac = (el - p0) / max(p1 - p0, 1e-9)
        lr = args.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * min(frac, 1.0))))
        if not patch:
            lr *= 0.5
        for g in opt.param_groups:
            g["lr"] = lr
        n_real = int(round(bs * args.real_share)) if len(rx) else 0
        xs, ys = [], []
        if n_real:
            x, y = batch(rx, ry, rng.integers(0, len(rx), n_real), rng, patch)
            xs.append(x)
            ys.append(y)
        x, y = batch(sx, sy, rng.integers(0, len(sx), bs - n_real), rng, patch)
        xs.append(x)
        ys.append(y)
        x, y = torch.cat(xs), torch.cat(ys)
        opt.zero_grad()
        loss = loss_fn(net(x), y)
        loss.backward()
        opt.step()
        step += 1
        if step % 200 == 0:
            msg = {"step": step, "min": round(el / 60, 2), "loss": round(loss.item(), 4),
                   "lr": round(lr, 5), "patch": patch}
            if step % 1000 == 0:
                msg["dice_heldout"] = round(dice_of(net, hx, hy), 4)
                msg["dice_real_val"] = round(dice_of(net, vx, vy), 4)
                # A checkpoint at every check, so a long run that is stopped keeps its work.
                torch.save(net.state_dict(), os.path.splitext(args.out)[0] + ".ckpt.pt")
            print(json.dumps(msg), flush=True)
            log.append(msg)

    net.eval()
    final = {"arch": args.arch, "input": args.input, "steps": step, "minutes": args.minutes,
             "seed": args.seed, "params": sum(p.numel() for p in net.parameters())}
    if not args.no_final_eval:
        final["dice_heldout"] = dice_of(net, hx, hy)
        final["dice_real_val"] = dice_of(net, vx, vy)
    print(json.dumps(final), flush=True)
    base = os.path.splitext(args.out)[0]
    torch.save(net.state_dict(), base + ".pt")
    with open(base + ".train.json", "w") as f:
        json.dump({"final": final, "log": log, "args": vars(args)}, f, indent=1)
    x = torch.zeros(1, 1, SIZE, SIZE)
    torch.onnx.export(net, (x,), args.out, input_names=["input"], output_names=["logits"],
                      opset_version=17, dynamo=False,
                      dynamic_axes={"input": {2: "h", 3: "w"}, "logits": {2: "h", 3: "w"}})
    print(f"wrote {args.out}", flush=True)


if __name__ == "__main__":
    main()
