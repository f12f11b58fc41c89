"""Guidance subnet: per-pixel SGA and LGA weights from the left image and features (GANet; paper §3.5).

One subnet per iCFR scale (the paper learns separate guidance per scale). It sees the left image
area-downsampled to the scale and the left features of that scale, runs a few 2D convs, and ends in
one 3×3 conv per aggregation layer: ``20·C`` channels (4 directions × 5 terms × C volume channels)
for an SGA layer, 75 for an LGA map. Layers can sit at the head's resolution (level 0) or at half of
it (level 1, for GANet-deep's stride-2 aggregation stages); level 1 has its own stride-2 trunk.
Weights are returned raw; :func:`frsnet.ops.sga.sga` and :func:`frsnet.ops.lga.lga` normalise them.
"""
from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.sga import weights_from_guidance

from .blocks import conv_bn_act


class Guidance(nn.Module):
    """Guidance weights for one scale.

    Args:
        feat_channels: channels of the left features at this scale.
        sga_layers: ``(volume channels C, level)`` per SGA layer, in the order the head uses them;
            level 0 = the head's resolution, 1 = half of it.
        num_lga: number of LGA weight maps (at level 0).
        hidden: trunk widths at level 0 and level 1.
        sga_groups: weight sets per SGA layer, each shared by ``C / sga_groups`` consecutive volume
            channels (its 3×3 conv then has ``20·sga_groups`` outputs); ``None``: one per channel (GANet).
        kernel: the weight heads' conv size, 3 (GANet) or 1 (9× fewer multiply-adds).

    ``forward(image (B, 3, H, W) normalised, feat (B, feat_channels, h, w))`` returns
    ``{"sga": [(B, 4, 5, C, h_l, w_l) per layer], "lga": [(B, 75, h, w) per map]}`` with
    ``h_1 = ceil(h / 2)``.
    """

    def __init__(self, feat_channels: int, sga_layers: Sequence[tuple[int, int]], num_lga: int = 1,
                 hidden: tuple[int, int] = (32, 48), image_channels: int = 16, sga_groups: int | None = None,
                 kernel: int = 3) -> None:
        super().__init__()
        self.sga_layers = [(int(c), int(lv)) for c, lv in sga_layers]
        if any(lv not in (0, 1) for _, lv in self.sga_layers):
            raise ValueError(f"guidance levels must be 0 or 1, got {self.sga_layers}")
        if kernel not in (1, 3):
            raise ValueError(f"guidance kernel must be 1 or 3, got {kernel}")
        # G weight sets per SGA layer, each shared by C / G consecutive volume channels (None: G = C)
        self.sga_groups = [c if sga_groups is None else int(sga_groups) for c, _ in self.sga_layers]
        bad = [(c, g) for (c, _), g in zip(self.sga_layers, self.sga_groups) if g < 1 or c % g]
        if bad:
            raise ValueError(f"sga_groups must divide every SGA layer's channels, got (channels, groups) {bad}")
        h0, h1 = hidden
        self.image_conv = conv_bn_act(3, image_channels, 3)
        self.trunk0 = nn.Sequential(
            conv_bn_act(image_channels + feat_channels, h0, 3),
            conv_bn_act(h0, h0, 3),
            conv_bn_act(h0, h0, 3),
        )
        self.trunk1 = None
        if any(lv == 1 for _, lv in self.sga_layers):
            self.trunk1 = nn.Sequential(conv_bn_act(h0, h1, 3, stride=2), conv_bn_act(h1, h1, 3), conv_bn_act(h1, h1, 3))
        widths = (h0, h1)
        pad = kernel // 2
        self.sga_heads = nn.ModuleList(
            nn.Conv2d(widths[lv], 20 * g, kernel, padding=pad, bias=False)
            for (_, lv), g in zip(self.sga_layers, self.sga_groups)
        )
        self.lga_heads = nn.ModuleList(
            nn.Sequential(conv_bn_act(h0, 16, kernel), nn.Conv2d(16, 75, kernel, padding=pad, bias=False))
            for _ in range(num_lga)
        )

    def forward(self, image: Tensor, feat: Tensor) -> dict[str, list[Tensor]]:  # noqa: D102
        size = tuple(feat.shape[-2:])
        # Area averaging is the right low-pass for an integer factor (FRSNet pads H, W to 48).
        img = F.interpolate(image, size=size, mode="area") if tuple(image.shape[-2:]) != size else image
        g0 = self.trunk0(torch.cat([self.image_conv(img.to(feat.dtype)), feat], dim=1))
        g1 = self.trunk1(g0) if self.trunk1 is not None else None
        levels = (g0, g1)
        sga = []
        for head, (c, lv), g in zip(self.sga_heads, self.sga_layers, self.sga_groups):
            w = weights_from_guidance(head(levels[lv]), g)  # (B, 4, 5, G, h_l, w_l)
            sga.append(w if g == c else w.repeat_interleave(c // g, dim=3))  # each set to its C / G channels
        lga = [head(g0) for head in self.lga_heads]
        return {"sga": sga, "lga": lga}
