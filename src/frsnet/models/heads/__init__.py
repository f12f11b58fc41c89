"""Prediction heads: cost volume + aggregation + regression at one iCFR scale (paper §3.2).

Contract (docs/contracts.md): ``head(left_feat, right_feat_warped, image=None) -> list[Tensor]``,
residual disparities coarsest level first, finest last, each ``(B, 1, h_l, w_l)`` in pixels of its
level; attributes ``level_factors`` (coarsest first, last is 1), ``num_disp``, ``symmetric``.
"""
