"""Segmentation networks of paper A's Table 2: plain U-Net, MultiResUNet (Ibtehaz and Rahman 2019)
and the lightweight MultiResUNet (3 MultiRes blocks down, a bridge, 3 up, ResPaths between).

Every network maps a 1-channel image (N, 1, H, W), H and W multiples of 2**depth, to one channel
of vessel logits of the same size (the two-class soft-max of the paper is a sigmoid of their
difference).
"""

import torch
import torch.nn as nn


def conv_bn(cin, cout, k, act=True):
    layers = [nn.Conv2d(cin, cout, k, padding=k // 2, bias=False), nn.BatchNorm2d(cout)]
    if act:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class MultiResBlock(nn.Module):
    """Three chained 3x3 convolutions (a 3x3, 5x5 and 7x7 receptive field) of W/6, W/3 and W/2
    filters, concatenated, plus a 1x1 residual shortcut (W = alpha * u)."""

    def __init__(self, cin, u, alpha=1.67):
        super().__init__()
        w = alpha * u
        c1, c2, c3 = int(w * 0.167), int(w * 0.333), int(w * 0.5)
        c1, c2, c3 = max(c1, 1), max(c2, 1), max(c3, 1)
        self.out_ch = c1 + c2 + c3
        self.shortcut = conv_bn(cin, self.out_ch, 1, act=False)
        self.c3 = conv_bn(cin, c1, 3)
        self.c5 = conv_bn(c1, c2, 3)
        self.c7 = conv_bn(c2, c3, 3)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x):
        # Each convolution carries its own batch norm (folded into it at export); the original's
        # extra norms after the concatenation and the sum would stay separate passes at run time.
        a = self.c3(x)
        b = self.c5(a)
        c = self.c7(b)
        return self.relu(torch.cat([a, b, c], 1) + self.shortcut(x))


class ResPath(nn.Module):
    """`length` residual units (3x3 conv plus 1x1 shortcut) on an encoder-decoder skip."""

    def __init__(self, ch, length):
        super().__init__()
        self.units = nn.ModuleList(
            nn.ModuleDict({"sc": conv_bn(ch, ch, 1, act=False), "conv": conv_bn(ch, ch, 3)})
            for _ in range(length)
        )
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x):
        for unit in self.units:
            x = self.relu(unit["conv"](x) + unit["sc"](x))
        return x


class MultiResUNet(nn.Module):
    """MultiResUNet with `len(widths) - 1` down/up levels; widths[-1] is the bridge. The original
    has widths 32..512 (4 levels) and ResPath lengths 4, 3, 2, 1."""

    def __init__(self, widths=(32, 64, 128, 256, 512), respath=(4, 3, 2, 1), alpha=1.67, s2d=1):
        super().__init__()
        self.depth = len(widths) - 1
        # s2d > 1: the view enters as s2d x s2d pixel blocks stacked as channels (space-to-depth)
        # and leaves the same way (depth-to-space), so every convolution runs at 1/s2d of the
        # resolution without dropping a pixel.
        self.s2d = s2d
        self.down = nn.ModuleList()
        self.paths = nn.ModuleList()
        cin = s2d * s2d
        skips = []
        for u, length in zip(widths[:-1], respath):
            blk = MultiResBlock(cin, u, alpha)
            self.down.append(blk)
            self.paths.append(ResPath(blk.out_ch, length))
            skips.append(blk.out_ch)
            cin = blk.out_ch
        self.bridge = MultiResBlock(cin, widths[-1], alpha)
        cin = self.bridge.out_ch
        self.ups = nn.ModuleList()
        self.up_blocks = nn.ModuleList()
        for u, skip in zip(reversed(widths[:-1]), reversed(skips)):
            self.ups.append(nn.ConvTranspose2d(cin, skip, 2, stride=2))
            blk = MultiResBlock(2 * skip, u, alpha)
            self.up_blocks.append(blk)
            cin = blk.out_ch
        self.head = nn.Conv2d(cin, s2d * s2d, 1)
        self.pool = nn.MaxPool2d(2)

    def forward(self, x):
        if self.s2d > 1:
            x = nn.functional.pixel_unshuffle(x, self.s2d)
        skips = []
        for blk, path in zip(self.down, self.paths):
            x = blk(x)
            skips.append(path(x))
            x = self.pool(x)
        x = self.bridge(x)
        for up, blk, s in zip(self.ups, self.up_blocks, reversed(skips)):
            x = blk(torch.cat([up(x), s], 1))
        x = self.head(x)
        if self.s2d > 1:
            x = nn.functional.pixel_shuffle(x, self.s2d)
        return x


class UNet(nn.Module):
    """Plain U-Net (Ronneberger et al.): two 3x3 conv-BN-ReLU per level, max-pool down,
    transposed convolution up, concatenated skips."""

    def __init__(self, widths=(16, 32, 64, 128, 256)):
        super().__init__()
        self.depth = len(widths) - 1
        self.down = nn.ModuleList()
        cin = 1
        for w in widths[:-1]:
            self.down.append(nn.Sequential(conv_bn(cin, w, 3), conv_bn(w, w, 3)))
            cin = w
        self.bridge = nn.Sequential(conv_bn(cin, widths[-1], 3), conv_bn(widths[-1], widths[-1], 3))
        cin = widths[-1]
        self.ups = nn.ModuleList()
        self.up_blocks = nn.ModuleList()
        for w in reversed(widths[:-1]):
            self.ups.append(nn.ConvTranspose2d(cin, w, 2, stride=2))
            self.up_blocks.append(nn.Sequential(conv_bn(2 * w, w, 3), conv_bn(w, w, 3)))
            cin = w
        self.head = nn.Conv2d(cin, 1, 1)
        self.pool = nn.MaxPool2d(2)

    def forward(self, x):
        skips = []
        for blk in self.down:
            x = blk(x)
            skips.append(x)
            x = self.pool(x)
        x = self.bridge(x)
        for up, blk, s in zip(self.ups, self.up_blocks, reversed(skips)):
            x = blk(torch.cat([up(x), s], 1))
        return self.head(x)


# The three networks of Table 2. The lightweight net: 3 MultiRes blocks down, a bridge, 3 up,
# one residual unit per ResPath, narrow filters, all at half resolution (space-to-depth), so that
# a 256x256 view takes milliseconds on one core.
ARCHS = {
    "unet": lambda: UNet((16, 32, 64, 128, 256)),
    "multiresunet": lambda: MultiResUNet((32, 64, 128, 256, 512), (4, 3, 2, 1)),
    "lightweight": lambda: MultiResUNet((16, 32, 48, 64), (1, 1, 1), alpha=1.0, s2d=2),
}


def build(name):
    return ARCHS[name]()
