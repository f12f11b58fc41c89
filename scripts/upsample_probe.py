"""How much do a file's guided up-samplers change the map? Per scale, on real pairs of ../shared/devval.

For each ``GuidedUpsample`` of the model (``upsample="guided"``, frsnet/models/upsample.py) it hooks the
forward pass and compares the module's output with bilinear up-sampling of the same input:

* ``mean |d|`` / ``max |d|``: px of that scale between the guided and the bilinear map;
* ``weights L1``: mean over pixels of sum_k |w_k - w_bilinear,k| (0: bilinear; 2: disjoint);
* ``edge share``: the share of pixels that move by more than 0.5 px.

``--strip OUT`` also writes the same weights without the up-samplers (bilinear, ``upsample:
bilinear`` in the metadata), to score the two side by side with scripts/devval_score.py. ``--time H W``
instead times one forward (two passes, the predict default) of the bundled ``frsnet_aa_fast`` with
bilinear and with guided up-sampling (new modules: the cost does not depend on their values), side by
side, median of 5 after one warm-up. Validation only: nothing is tuned here.

    OMP_NUM_THREADS=1 python scripts/upsample_probe.py --weights runs/r16_gx/frsnet_aa_fast_step0000150.safetensors \\
        --group "Middlebury 2005" --limit 4 --strip runs/avg/gx150_bilinear.safetensors
"""
from __future__ import annotations

import argparse

import torch

import frsnet
from frsnet.data.index import IndexDataset
from frsnet.models.refinement import upsample_disparity
from frsnet.weights_io import read_metadata, save_weights


def probe(model, items) -> dict[str, dict[str, float]]:
    """``{scale: {mean_px, max_px, weights_l1, moved_share}}`` averaged over ``items`` (one pass each)."""
    acc: dict[str, list[tuple[float, float, float, float]]] = {}

    def hook(name):
        def record(mod, inputs, out):
            disp, guide = inputs
            bil = upsample_disparity(disp.float(), tuple(guide.shape[-2:]))
            w, _ = mod.weights(disp.float(), guide)
            prior = torch.softmax(mod.prior.repeat(1, disp.shape[-2], disp.shape[-1])[None], 1)
            diff = (out - bil).abs()
            acc.setdefault(name, []).append((float(diff.mean()), float(diff.max()),
                                             float((w - prior).abs().sum(1).mean()), float((diff > 0.5).float().mean())))
        return record

    handles = [up.register_forward_hook(hook(k)) for k, up in model.upsamplers.items()]
    try:
        with torch.no_grad():
            for item in items:
                model(item["left"][None], item["right"][None])
    finally:
        for h in handles:
            h.remove()
    keys = ("mean_px", "max_px", "weights_l1", "moved_share")
    return {s: {k: sum(r[i] for r in rows) / len(rows) for i, k in enumerate(keys)} for s, rows in acc.items()}


def time_both(h: int, w: int, runs: int = 5) -> None:
    import statistics
    import time

    from frsnet.api import with_passes

    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    nets = {"bilinear": frsnet.create_model("frsnet_aa_fast", weights="default"),
            "guided": frsnet.create_model("frsnet_aa_fast", weights="default", warm_start=True, upsample="guided")}
    times: dict[str, list[float]] = {k: [] for k in nets}
    with torch.no_grad():
        for k, net in nets.items():
            with_passes(net.eval(), 2)(left, right)  # warm-up
        for _ in range(runs):  # interleaved, so drift hits both alike
            for k, net in nets.items():
                t0 = time.perf_counter()
                with_passes(net, 2)(left, right)
                times[k].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"{h}x{w}, two passes, {torch.get_num_threads()} threads: bilinear {med['bilinear']:.3f} s, "
          f"guided {med['guided']:.3f} s ({med['guided'] / med['bilinear']:.2f}x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--weights", help="a .safetensors file trained with upsample=guided")
    ap.add_argument("--time", type=int, nargs=2, metavar=("H", "W"), help="time bilinear vs guided at H x W")
    ap.add_argument("--data-root", default="../shared/devval")
    ap.add_argument("--group", default="Middlebury 2005", help="substring of the manifest group to use")
    ap.add_argument("--limit", type=int, default=4, help="pairs (the first of the group)")
    ap.add_argument("--strip", metavar="OUT", help="also write the weights without the up-samplers here")
    args = ap.parse_args()
    if args.time:
        return time_both(*args.time)
    if not args.weights:
        ap.error("--weights is required (or --time H W)")
    model = frsnet.create_model(weights=args.weights).eval()
    if getattr(model, "upsamplers", None) is None:
        raise SystemExit(f"{args.weights}: the model has no guided up-samplers (upsample != guided)")
    ds = IndexDataset(args.data_root)
    items = [ds[i] for i in [i for i, g in enumerate(ds.groups) if args.group in g][: args.limit]]
    print(f"{args.weights}: one pass on {len(items)} pairs of '{args.group}'\n")
    print("| scale | mean abs(guided - bilinear) px | max px | weights L1 | share moved > 0.5 px |")
    print("|---|---|---|---|---|")
    for s, r in sorted(probe(model, items).items(), key=lambda kv: -int(kv[0])):
        print(f"| 1/{s} | {r['mean_px']:.4f} | {r['max_px']:.3f} | {r['weights_l1']:.3f} | {100 * r['moved_share']:.2f} % |")
    if args.strip:
        model.upsamplers = None
        model.config["upsample"] = "bilinear"
        meta = {k: v for k, v in read_metadata(args.weights).items() if k not in ("config", "model", "format")}
        save_weights(model, args.strip, metadata={**meta, "stripped": "guided up-samplers removed (upsample_probe.py)"})
        print(f"\nwrote {args.strip} (the same weights, bilinear up-sampling)")


if __name__ == "__main__":
    main()
