"""Shared stacked-hourglass feature extractor (paper §3.1; GANet/AANet+ style).

``conv_start`` (3×3, 5×5 stride 3, 3×3) brings the image to 1/3; a two-pass hourglass
with four stride-2 levels gives the decoder features at 1/3, 1/6, 1/12, 1/24, 1/48.
"""
from __future__ import annotations

from torch import Tensor, nn

from frsnet.ops.strips import map_row_strips, use_strips

from .blocks import Hourglass, conv_bn_act

#: Down-sampling factor of each output, finest first.
SCALES = (3, 6, 12, 24, 48)


class FeatureExtractor(nn.Module):
    """Image ``(B, 3, H, W)`` (normalised, H and W divisible by 48) → features, finest first.

    Returns ``{3: (B, c0, H/3, W/3), 6: (B, c1, H/6, W/6), 12: …, 24: …, 48: (B, c4, H/48, W/48)}``,
    keyed by the down-sampling factor. Default channels 32/48/64/96/128.
    """

    scales = SCALES

    def __init__(self, channels=(32, 48, 64, 96, 128), deformable: bool = True) -> None:
        super().__init__()
        c0 = channels[0]
        self.channels = dict(zip(SCALES, channels))
        self.conv_start = nn.Sequential(
            conv_bn_act(3, c0, 3, 1),
            conv_bn_act(c0, c0, 5, 3, padding=2),
            conv_bn_act(c0, c0, 3, 1),
        )
        self.hourglass = Hourglass(channels, deformable=deformable)

    def forward(self, image: Tensor) -> dict[int, Tensor]:
        h, w = image.shape[-2:]
        if h % 48 or w % 48:
            raise ValueError(f"FeatureExtractor needs H, W divisible by 48, got {h}x{w} (FRSNet pads for you)")
        if use_strips(self):  # eval: the full-resolution convolutions in row strips (exact, ±3 px field)
            x = self.conv_start[2](map_row_strips(self.conv_start[:2], [(image, 1)], 3, halo=6))
        else:
            x = self.conv_start(image)
        feats = self.hourglass(x)
        return dict(zip(SCALES, feats))
