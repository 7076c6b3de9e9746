"""Turns an exported lightweight model (models/lightweight.onnx) back into a PyTorch state dict, so
that training can go on from the bundled model (`train.py --init OUT.pt`) without its original
checkpoint.

  /work/torchvenv/bin/python tools/train/onnx_init.py --data DATA --onnx models/lightweight.onnx \
      --out OUT.pt

The export folds every batch norm into its convolution (W' = W * g / s, b' = beta - g * mu / s).
Each convolution of the network gets W' and its batch norm is set so that evaluation mode
computes exactly the folded network: the per-channel mean m and variance v of the convolution's
output z = W' x are measured on training views (DATA, as tools/train/make_dataset.sh writes it),
and the norm becomes running mean m, running variance v, weight sqrt(v + eps), bias m + b'. In
training mode the norm then normalises by batch statistics close to m and v, so training starts
near the exported model instead of from a different scale in every layer. The ONNX convolutions
are matched to the network's in the order the forward pass runs them, each checked by shape; the
script ends by checking that the rebuilt network's output equals ONNX Runtime's.
"""

import argparse
import os
import sys

import numpy as np
import onnx
import torch
import torch.nn as nn
from onnx import numpy_helper

sys.path.insert(0, os.path.dirname(__file__))
import models  # noqa: E402
import train  # noqa: E402


def onnx_convs(path):
    """(kind, weight, bias) of every Conv / ConvTranspose node, in graph order."""
    g = onnx.load(path).graph
    init = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    out = []
    for node in g.node:
        if node.op_type in ("Conv", "ConvTranspose"):
            w = init[node.input[1]]
            b = init[node.input[2]] if len(node.input) > 2 else None
            out.append((node.op_type, w, b))
    return out


def conv_order(net, x):
    """The network's convolution modules in the order the forward pass calls them, each with
    the batch norm that follows it (None for the plain convolutions)."""
    bn_of = {}
    for mod in net.modules():
        if isinstance(mod, nn.Sequential):
            kids = list(mod)
            for a, b in zip(kids, kids[1:]):
                if isinstance(a, nn.Conv2d) and isinstance(b, nn.BatchNorm2d):
                    bn_of[a] = b
    order = []
    hooks = [
        m.register_forward_hook(lambda m, i, o: order.append(m))
        for m in net.modules()
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d))
    ]
    with torch.no_grad():
        net(x)
    for h in hooks:
        h.remove()
    return [(m, bn_of.get(m)) for m in order]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="folder of tools/train/make_dataset.sh")
    ap.add_argument("--onnx", required=True)
    ap.add_argument("--arch", choices=sorted(models.ARCHS), default="lightweight")
    ap.add_argument("--input", choices=["dehaze", "plain"], default="dehaze")
    ap.add_argument("--views", type=int, default=64, help="training views for the statistics")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)

    net = models.build(args.arch).eval()
    sx, _ = train.load_sim(os.path.join(args.data, "sim"), args.input)
    rng = np.random.default_rng(0)
    pick = rng.choice(len(sx), size=min(args.views, len(sx)), replace=False)
    xs = torch.from_numpy(sx[np.sort(pick)].astype(np.float32) / 255.0)[:, None]

    order = conv_order(net, xs[:1])
    convs = onnx_convs(args.onnx)
    if len(order) != len(convs):
        sys.exit(f"{len(order)} convolutions in the network, {len(convs)} in {args.onnx}")
    for (mod, bn), (kind, w, b) in zip(order, convs):
        want = "ConvTranspose" if isinstance(mod, nn.ConvTranspose2d) else "Conv"
        if kind != want or tuple(mod.weight.shape) != w.shape:
            sys.exit(f"convolution mismatch: {kind} {w.shape} against {mod} {tuple(mod.weight.shape)}")
        with torch.no_grad():
            mod.weight.copy_(torch.from_numpy(np.array(w)))
            bias = torch.zeros(w.shape[1] if kind == "ConvTranspose" else w.shape[0])
            if b is not None:
                bias = torch.from_numpy(np.array(b))
            if bn is None:
                mod.bias.copy_(bias)
            else:
                # Identity norm plus the folded bias: evaluation mode is now the folded network.
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
                bn.weight.fill_(1.0)
                bn.bias.copy_(bias)

    # Statistics of every normed convolution's output z = W' x on the training views.
    stats = {}
    def hook(mod, inp, out):
        s = stats.setdefault(mod, [0.0, 0.0, 0])
        z = out.double()
        s[0] = s[0] + z.sum((0, 2, 3))
        s[1] = s[1] + (z * z).sum((0, 2, 3))
        s[2] += z.shape[0] * z.shape[2] * z.shape[3]
    hooks = [mod.register_forward_hook(hook) for mod, bn in order if bn is not None]
    with torch.no_grad():
        for i in range(0, len(xs), 8):
            net(xs[i : i + 8])
    for h in hooks:
        h.remove()
    with torch.no_grad():
        for mod, bn in order:
            if bn is None:
                continue
            s1, s2, n = stats[mod]
            m = s1 / n
            v = (s2 / n - m * m).clamp_min(1e-8)
            folded_bias = bn.bias.double().clone()
            bn.running_mean.copy_(m)
            bn.running_var.copy_(v)
            bn.weight.copy_(torch.sqrt(v + bn.eps))
            bn.bias.copy_(m + folded_bias)

    # The rebuilt network must compute what ONNX Runtime computes from the file.
    import onnxruntime as ort

    sess = ort.InferenceSession(args.onnx, providers=["CPUExecutionProvider"])
    ref = np.concatenate([sess.run(None, {"input": xs[i : i + 1].numpy()})[0] for i in range(2)])
    with torch.no_grad():
        got = net(xs[:2]).numpy()
    diff = float(np.abs(ref - got).max())
    agree = float(((ref > 0) == (got > 0)).mean())
    print(f"max |torch - onnxruntime| = {diff:.2e} (logits up to {np.abs(ref).max():.1f}); "
          f"same sign on {agree * 100:.4f} % of pixels")
    if diff > 1e-3 * max(1.0, float(np.abs(ref).max())):
        sys.exit("the rebuilt network does not reproduce the ONNX model")
    torch.save(net.state_dict(), args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
