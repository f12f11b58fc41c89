"""Small convolution blocks shared by the extractor, heads and refinement."""
from __future__ import annotations

from collections.abc import Callable, Sequence

import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.deform_conv import ModulatedDeformConv2d
from frsnet.ops.layout import cat_channels
from frsnet.ops.strips import map_row_strips


def conv_bn_act(cin: int, cout: int, k: int = 3, stride: int = 1, padding: int | None = None,
                dilation: int = 1, act: bool = True, deformable: bool = False, groups: int = 1) -> nn.Sequential:
    """Conv (optionally modulated-deformable) + BatchNorm + LeakyReLU(0.2)."""
    if padding is None:
        padding = dilation * (k - 1) // 2
    conv = (
        ModulatedDeformConv2d(cin, cout, k, stride, padding, dilation, groups=groups)
        if deformable
        else nn.Conv2d(cin, cout, k, stride, padding, dilation, bias=False)
    )
    layers: list[nn.Module] = [conv, nn.BatchNorm2d(cout)]
    if act:
        layers.append(nn.LeakyReLU(0.2, inplace=True))
    return nn.Sequential(*layers)


class Conv2x(nn.Module):
    """Resolution change then fusion with a skip (GANet's hourglass step).

    ``deconv=True``: 4×4 stride-2 transposed conv (×2 up); else 3×3 stride-2 conv (×2 down).
    The result is concatenated with ``skip`` (same size) and fused by a 3×3 conv back to
    ``cout`` channels. Shapes: ``x (B, cin, h, w)``, ``skip (B, cout, h', w')`` → ``(B, cout, h', w')``.
    """

    def __init__(self, cin: int, cout: int, deconv: bool = False, deformable: bool = False) -> None:
        super().__init__()
        if deconv:
            self.resample = nn.Sequential(
                nn.ConvTranspose2d(cin, cout, 4, 2, 1, bias=False), nn.BatchNorm2d(cout), nn.LeakyReLU(0.2, inplace=True)
            )
        else:
            self.resample = conv_bn_act(cin, cout, 3, 2, deformable=False)
        self.fuse = conv_bn_act(2 * cout, cout, 3, 1, deformable=deformable, groups=2 if deformable else 1)

    def forward(self, x: Tensor, skip: Tensor) -> Tensor:
        x = self.resample(x)
        if x.shape[-2:] != skip.shape[-2:]:  # defensive: odd sizes never reach here after padding
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.fuse(cat_channels([x, skip]))


class Hourglass(nn.Module):
    """Two-pass stacked hourglass over 4 stride-2 levels (GANet/AANet+ feature & refinement trunk).

    Input ``(B, c0, H, W)`` with H, W divisible by 16. Returns the decoder outputs of the
    second pass, finest first: ``[(B, c0, H, W), (B, c1, H/2, W/2), …, (B, c4, H/16, W/16)]``.
    ``deformable`` makes the two coarsest encoder steps of both passes deformable (AANet+).
    """

    def __init__(self, channels=(32, 48, 64, 96, 128), deformable: bool = True) -> None:
        super().__init__()
        c0, c1, c2, c3, c4 = channels
        self.channels = tuple(channels)
        self.down_a = nn.ModuleList([
            conv_bn_act(c0, c1, 3, 2),
            conv_bn_act(c1, c2, 3, 2),
            conv_bn_act(c2, c3, 3, 2, deformable=deformable, groups=1),
            conv_bn_act(c3, c4, 3, 2, deformable=deformable, groups=1),
        ])
        self.up_a = nn.ModuleList([Conv2x(c4, c3, True), Conv2x(c3, c2, True), Conv2x(c2, c1, True), Conv2x(c1, c0, True)])
        self.down_b = nn.ModuleList([
            Conv2x(c0, c1), Conv2x(c1, c2), Conv2x(c2, c3, deformable=deformable), Conv2x(c3, c4, deformable=deformable)
        ])
        self.up_b = nn.ModuleList([Conv2x(c4, c3, True), Conv2x(c3, c2, True), Conv2x(c2, c1, True), Conv2x(c1, c0, True)])

    def forward(self, x: Tensor) -> list[Tensor]:
        skips = [x]
        for layer in self.down_a:
            skips.append(layer(skips[-1]))
        # skips: [l0, l1, l2, l3, l4]; decoder pass a
        y = skips[4]
        dec = [y]
        for i, layer in enumerate(self.up_a):
            y = layer(y, skips[3 - i])
            dec.append(y)
        # dec: [l4, l3', l2', l1', l0']; encoder pass b re-uses pass-a decoder outputs as skips
        enc = [dec[4]]
        for i, layer in enumerate(self.down_b):
            enc.append(layer(enc[-1], dec[3 - i]))
        y = enc[4]
        outs = [y]
        for i, layer in enumerate(self.up_b):
            y = layer(y, enc[3 - i])
            outs.append(y)
        return outs[::-1]  # finest first

    def forward_finest(self, x: Tensor, tail: Callable[..., Tensor] | None = None,
                       extra: Sequence[tuple[Tensor, int]] = (), tail_halo: int = 0,
                       rows: int | None = None) -> Tensor:
        """Eval, lean: ``tail(forward(x)[0], *extra)`` (the finest output itself without ``tail``).

        The steps that touch the two finest levels run in row strips
        (:func:`frsnet.ops.strips.map_row_strips`; each is a stride-2 3×3 or 4×4 convolution plus a 3×3
        fusion, a field of ±3 rows of its finer level, so the halo is exact), the coarser levels whole
        (the deformable steps among them see the whole map); every skip is released after its last use.
        Besides ``x``, only the first decoder's finest output is ever whole at the input's resolution,
        where :meth:`forward` holds five such maps plus their concatenations. ``extra``:
        ``(tensor, factor)`` inputs of ``tail`` on ``x``'s grid (factor 1 = ``x``'s resolution);
        ``tail_halo``: its receptive field in rows. The caller should not keep a reference to ``x``.
        """
        skips: list[Tensor | None] = [x]
        del x
        for i, layer in enumerate(self.down_a):  # level i -> i + 1
            skips.append(_step(layer, [(skips[-1], i)], i + 1, rows))
        y = skips[4]
        dec: list[Tensor | None] = [y]
        for i, layer in enumerate(self.up_a):  # level 4 - i -> 3 - i, fused with skip 3 - i
            y = _step(layer, [(y, 4 - i), (skips[3 - i], 3 - i)], 3 - i, rows)
            skips[3 - i] = None
            dec.append(y)
        enc: list[Tensor | None] = [dec[4]]
        for i, layer in enumerate(self.down_b):  # level i -> i + 1, fused with decoder output i + 1
            enc.append(_step(layer, [(enc[-1], i), (dec[3 - i], i + 1)], i + 1, rows))
            dec[3 - i] = None
        del dec
        y = enc[4]
        for i, layer in enumerate(self.up_b[:-1]):
            y = _step(layer, [(y, 4 - i), (enc[3 - i], 3 - i)], 3 - i, rows)
            enc[3 - i] = None

        def last(y_strip: Tensor, skip_strip: Tensor, *extra_strips: Tensor) -> Tensor:
            out = self.up_b[-1](y_strip, skip_strip)
            return out if tail is None else tail(out, *extra_strips)

        return map_row_strips(last, [(y, 2), (enc[0], 1), *extra], 1, halo=4 + tail_halo, rows=rows)


#: Hourglass levels (0 = the input's resolution) whose steps :meth:`Hourglass.forward_finest` runs in strips.
_STRIP_LEVELS = 1


def _step(layer: nn.Module, inputs: list[tuple[Tensor, int]], out_level: int, rows: int | None) -> Tensor:
    """One hourglass step on ``(tensor, level)`` inputs; in row strips when it touches a fine level.

    A step between levels ``l`` and ``l + 1`` (3×3 or 4×4 stride-2 resampling, then a 3×3 fusion) sees
    ±3 rows of level ``l``: a halo of ``4·2^l`` input-resolution rows is exact. Deformable layers (their
    offsets reach anywhere) always run whole.
    """
    finest = min(out_level, *(lv for _, lv in inputs))
    if finest > _STRIP_LEVELS or any(isinstance(m, ModulatedDeformConv2d) for m in layer.modules()):
        return layer(*(t for t, _ in inputs))
    return map_row_strips(layer, [(t, 2 ** lv) for t, lv in inputs], 2 ** out_level,
                          halo=4 * 2 ** finest, rows=rows)
