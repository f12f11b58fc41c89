"""Session 17's speed-ups of the final steps, each side by side with the code it replaced, in one run.

**Guided median.** ``before`` is the session-16 implementation, kept here verbatim for the comparison: each bisection step
made fresh ``K``-plane temporaries (``torch.where(values <= mid, weights, 0).sum(0)``) and the window
weights one exponential per neighbour; ``after`` is :func:`frsnet.models.guided_median.guided_median`
(compare into a float buffer made once, multiply in place, sum into a buffer; the weights' exponents
written into the output and exponentiated once). Both run in turn on the same maps, and their outputs
are compared (they must be equal).

**Edge propagation.** Its sparse scoring samples the right image at each candidate's match for the
active pixels' neighbourhoods; session 16 gathered the two neighbouring pixels of every sample with
index look-ups (``_sample_rows_before``, kept here), session 17 uses one ``grid_sample`` with
:func:`~frsnet.ops.warp.warp`'s normalisation (:func:`frsnet.models.propagation._sample_rows`). Timed
on Motorcycle's edge propagation of the bundled network's map (the two sampling functions swapped in
turn), outputs compared.

    python scripts/final_steps_speed.py [--threads 2] [--repeats 5]
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from postprocess_cost import interleaved  # noqa: E402

from frsnet.models.edge_propagation import dilated_window, window_offsets  # noqa: E402
from frsnet.models.guided_median import STRIP_PIXELS, guided_median  # noqa: E402


def _weights_before(image, radius, dilation, sigma_color, sigma_space):
    h, w = image.shape[-2:]
    p = radius * dilation
    padded = F.pad(image, [p] * 4, mode="replicate")
    out = []
    for dy, dx in zip(*(o.long().tolist() for o in window_offsets(2 * radius + 1, dilation, image))):
        q = padded[..., p + dy:p + dy + h, p + dx:p + dx + w]
        colour = ((q - image) ** 2).sum(1, keepdim=True)
        out.append(torch.exp(-colour / (2 * sigma_color ** 2) - (dy * dy + dx * dx) / (2 * sigma_space ** 2)))
    return torch.stack(out)


def _median_before(values, weights, precision):
    lo = values.amin(0) - precision
    hi = values.amax(0)
    half = weights.sum(0) / 2
    steps = max(0, math.ceil(math.log2(max(float((hi - lo).max()), precision) / precision)))
    for _ in range(steps):
        mid = (lo + hi) / 2
        below = torch.where(values <= mid, weights, 0.0).sum(0)
        reached = below >= half
        hi = torch.where(reached, mid, hi)
        lo = torch.where(reached, lo, mid)
    above = torch.where(values > lo, values, torch.full_like(values, float("inf")))
    return above.amin(0)


def before(disp, image, radius=3, dilation=3, sigma_color=0.1, sigma_space=7.0, precision=0.05):
    """Session 16's guided_median (same strips, same result)."""
    h, w = disp.shape[-2:]
    p = radius * dilation
    strip = max(1, STRIP_PIXELS // (w * disp.shape[0]))
    out = []
    for y0 in range(0, h, strip):
        y1 = min(h, y0 + strip)
        a, b = max(0, y0 - p), min(h, y1 + p)
        vals = dilated_window(disp[..., a:b, :], 2 * radius + 1, dilation).transpose(0, 1).unsqueeze(2)
        vals = vals[..., y0 - a:y1 - a, :]
        wts = _weights_before(image[..., a:b, :], radius, dilation, sigma_color, sigma_space)[..., y0 - a:y1 - a, :]
        med = _median_before(vals, wts, precision)
        pick = (vals == med.unsqueeze(0)).float().argmax(0, keepdim=True)
        out.append(vals.gather(0, pick).squeeze(0))
    return torch.cat(out, -2)


def _sample_rows_before(flat, rows, x, w):
    """Session 16's sampler: ``flat (B*H*W, C)``, row starts ``rows (N,)``, ``x (N,)`` px → ``(N, C)``."""
    x0 = torch.floor(x).clamp(0, w - 1)
    t = (x - x0).clamp(0, 1).unsqueeze(1).to(flat.dtype)
    x0 = x0.long()
    out = flat[rows + x0] * (1 - t) + flat[rows + (x0 + 1).clamp(max=w - 1)] * t
    inside = ((x >= 0) & (x <= w - 1)).unsqueeze(1).to(flat.dtype)
    return out * inside


def _edge_cases(repeats: int) -> None:
    import frsnet.models.propagation as P
    from frsnet.api import load_model
    from frsnet.models.edge_propagation import propagate_edges
    from skimage.data import stereo_motorcycle

    after = P._sample_rows

    def before_adapter(right, idx, x):  # the old call on the new signature
        b, c, h, w = right.shape
        return _sample_rows_before(right.permute(0, 2, 3, 1).reshape(-1, c), idx - idx % w, x, w)

    left, right, _ = stereo_motorcycle()
    lt, rt = (torch.from_numpy(np.ascontiguousarray(v)).permute(2, 0, 1)[None].float() / 255 for v in (left, right))
    net = load_model()
    net.edge_propagation = net.occlusion_fill = net.guided_median = None
    disp = net(lt, rt)

    def run(fn):
        def go():
            P._sample_rows = fn
            try:
                return propagate_edges(disp, lt, rt)
            finally:
                P._sample_rows = after
        return go

    a, b = run(before_adapter)(), run(after)()
    diff = (a - b).abs()
    t_before, t_after = interleaved([run(before_adapter), run(after)], repeats)
    print(f"  edge propagation, Motorcycle 741x500 (the network's own map): before {t_before:.3f} s, after "
          f"{t_after:.3f} s, {t_before / t_after:.2f}x faster; outputs differ at {float((diff > 0).float().mean()) * 100:.3f} % "
          f"of the pixels (max {float(diff.max()):.3f} px: near-ties of the correlation)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from skimage.data import stereo_motorcycle

    left, _, gt = stereo_motorcycle()
    img = torch.from_numpy(np.ascontiguousarray(left)).permute(2, 0, 1)[None].float() / 255
    disp = torch.from_numpy(np.nan_to_num(gt, posinf=0.0).astype(np.float32))[None, None]  # a real map's structure
    g = torch.Generator().manual_seed(0)
    cases = {"Motorcycle 741x500 (its ground truth as the map)": (disp, img),
             "random 1920x960 map (every window spread: the worst case)":
                 (torch.rand(1, 1, 960, 1920, generator=g) * 100, torch.rand(1, 3, 960, 1920, generator=g))}
    print(f"{args.threads} threads, medians of {args.repeats}, run in turn:")
    print("  guided median:")
    with torch.no_grad():
        for label, (d, im) in cases.items():
            assert torch.equal(before(d, im), guided_median(d, im)), "the two implementations disagree"
            t_before, t_after = interleaved([lambda: before(d, im), lambda: guided_median(d, im)], args.repeats)
            print(f"  {label}: before {t_before:.3f} s, after {t_after:.3f} s, {t_before / t_after:.2f}x faster "
                  "(outputs equal)")
        _edge_cases(args.repeats)


if __name__ == "__main__":
    main()
