"""GAHead: GANet's guided aggregation as an iCFR prediction head (paper §3.5).

Per scale: a symmetric 4D concatenation volume ``(B, 2C, D_cv, h, w)`` of the left and warped right
features, a 3D conv down to ``channels``, SGA blocks (semi-global aggregation with weights from the
per-scale guidance subnet), a 3D conv to one channel giving the cost ``(B, D_cv, h, w)``, LGA on the
cost, and soft-argmin over the volume's hypotheses → residual disparity ``(B, 1, h, w)`` in pixels of
the head's scale.

Paper improvements (§3.5, on by default): ``extra_sga`` puts an SGA block where GANet has a 3D conv
block; ``lga_iterations = 3`` applies LGA three times with the same weights.
"""
from __future__ import annotations

from torch import Tensor, nn

from frsnet.ops.conv3d import Conv3dAs2d
from frsnet.ops.cost_volume import concat_volume, hypotheses
from frsnet.ops.lga import lga
from frsnet.ops.regression import soft_argmin
from frsnet.ops.sga import sga

from ..guidance import Guidance


def conv3d_bn(cin: int, cout: int, k: int = 3, stride: int = 1, act: bool = True) -> nn.Sequential:
    """3D conv (no bias) + BatchNorm3d (+ ReLU). ``(B, cin, D, h, w) -> (B, cout, D/s, h/s, w/s)``.

    The conv is :class:`~frsnet.ops.conv3d.Conv3dAs2d` (an ``nn.Conv3d`` that runs as 2D convs on
    the CPU, ~5× faster there)."""
    layers: list[nn.Module] = [Conv3dAs2d(cin, cout, k, stride, k // 2, bias=False), nn.BatchNorm3d(cout)]
    if act:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class SGABlock(nn.Module):
    """GANet's SGA block: ``relu(x + BN(conv3d(relu(BN(sga(x, w))))))``, shape-preserving.

    ``forward(x (B, C, D, h, w), weights (B, 4, 5, C, h, w))``.
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.channels = channels
        self.bn_act = nn.Sequential(nn.BatchNorm3d(channels), nn.ReLU(inplace=True))
        self.refine = conv3d_bn(channels, channels, act=False)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: Tensor, weights: Tensor) -> Tensor:  # noqa: D102
        return self.act(x + self.refine(self.bn_act(sga(x, weights))))


class GAHead(nn.Module):
    """Prediction head with guided aggregation (contract in :mod:`frsnet.models.heads`).

    Args:
        in_channels: feature channels ``C`` at this scale (the volume has ``2C``).
        num_disp: ``D_cv`` hypotheses.
        symmetric: hypotheses ``−D/2 … D/2−1`` (iCFR) or ``0 … D−1``.
        channels: 3D aggregation width.
        num_sga: SGA blocks in GANet's arrangement (≥ 1); ``extra_sga`` adds one in place of the
            3D conv block that follows the first SGA block.
        lga_iterations: LGA applications with shared weights (0 disables LGA).
        guidance_hidden: guidance trunk width.
        guidance_groups: SGA weight sets shared across channel groups (:class:`~frsnet.models.guidance.
            Guidance`'s ``sga_groups``; ``None``: one per channel, as GANet).
        guidance_kernel: the guidance weight heads' conv size (3, GANet; or 1).

    ``forward(left (B, C, h, w), right_warped (B, C, h, w), image (B, 3, H, W))`` → ``[(B, 1, h, w)]``;
    with ``return_scores=True`` also ``[(B, D, h, w)]``, the negated costs (logits of the soft-argmin).
    """

    level_factors = (1,)
    returns_scores = True

    def __init__(self, in_channels: int, num_disp: int = 4, symmetric: bool = True, channels: int = 16,
                 num_sga: int = 2, extra_sga: bool = True, lga_iterations: int = 3, guidance_hidden: int = 32,
                 guidance_groups: int | None = None, guidance_kernel: int = 3) -> None:
        super().__init__()
        if num_disp < 1 or num_sga < 1 or lga_iterations < 0:
            raise ValueError(f"GAHead needs num_disp >= 1, num_sga >= 1, lga_iterations >= 0; got "
                             f"{num_disp}, {num_sga}, {lga_iterations}")
        self.num_disp = num_disp
        self.symmetric = symmetric
        self.lga_iterations = lga_iterations
        self.conv_start = conv3d_bn(2 * in_channels, channels)
        # GANet order: SGA, (3D conv | SGA), SGA, ... : the second layer is the one the paper swaps.
        n_total = num_sga + (1 if extra_sga else 0)
        self.sga_blocks = nn.ModuleList(SGABlock(channels) for _ in range(n_total))
        self.mid_conv = None if extra_sga else conv3d_bn(channels, channels)
        self.to_cost = Conv3dAs2d(channels, 1, 3, 1, 1, bias=False)
        # Zero-residual prior (as in AAHead): uniform costs over −D/2 … D/2−1 average −0.5 px per scale,
        # −46 px over FRSNet-GA's five scales at initialisation. Start from zero costs plus a learnable
        # per-hypothesis offset 2|d| (added after LGA, whose signed weights would average it away), so
        # every head starts close to the identity (mean residual −0.03 px for D = 4).
        self.cost_prior = None
        if symmetric:
            nn.init.zeros_(self.to_cost.weight)
            self.cost_prior = nn.Parameter(2.0 * hypotheses(num_disp, True).abs().view(1, num_disp, 1, 1))
        self.guidance = Guidance(in_channels, [(channels, 0)] * n_total, num_lga=1 if lga_iterations else 0,
                                 hidden=(guidance_hidden, guidance_hidden), sga_groups=guidance_groups,
                                 kernel=guidance_kernel)

    def forward(self, left: Tensor, right: Tensor, image: Tensor | None = None,  # noqa: D102
                return_scores: bool = False) -> list[Tensor] | tuple[list[Tensor], list[Tensor]]:
        if image is None:
            raise ValueError("GAHead needs the left image for its guidance subnet (image=None given)")
        g = self.guidance(image, left)
        x = self.conv_start(concat_volume(left, right, self.num_disp, self.symmetric))
        blocks = list(self.sga_blocks)
        x = blocks[0](x, g["sga"][0])
        if self.mid_conv is not None:
            x = self.mid_conv(x)
        for block, w in zip(blocks[1:], g["sga"][1:]):
            x = block(x, w)
        cost = self.to_cost(x).squeeze(1)  # (B, D, h, w)
        if self.lga_iterations:
            cost = lga(cost, g["lga"][0], iterations=self.lga_iterations)
        if self.cost_prior is not None:
            cost = cost + self.cost_prior.to(cost.dtype)
        disp = [soft_argmin(cost, symmetric=self.symmetric, similarity=False)]
        return (disp, [-cost]) if return_scores else disp
