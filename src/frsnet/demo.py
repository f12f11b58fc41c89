"""``make demo`` (``python -m frsnet.demo``): ``frsnet predict`` on a real stereo pair, with its error.

The pair is Middlebury 2014 *Motorcycle* as shipped (reduced to 741x500) by scikit-image. It is
written out as PNGs first, then the ordinary ``frsnet predict`` command runs on those files, and the
prediction is scored against the ground truth at the ground truth's resolution (EPE and bad-2.0 over
the pixels that have ground truth; the inf pixels have none).

Uses the bundled ``frsnet_aa`` weights when the package ships them; until it does it says so and
runs an untrained (random-weight) model, so only the pipeline is shown, not the accuracy.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from frsnet.registry import DEFAULT_MODEL as MODEL  # noqa: E402


def _write_inputs(out: Path) -> tuple[Path, Path, Path]:
    try:
        from skimage import data
    except ImportError:
        raise SystemExit("frsnet demo: scikit-image is needed for the sample pair (pip install scikit-image)")
    import numpy as np

    from frsnet.io.atomic import atomic_path
    from frsnet.io.images import write_image
    from frsnet.io.pfm import write_pfm

    left, right, gt = data.stereo_motorcycle()  # uint8 (H, W, 3) x2, float32 (H, W) px, inf = no GT
    out.mkdir(parents=True, exist_ok=True)
    lp, rp, gp = out / "motorcycle_left.png", out / "motorcycle_right.png", out / "motorcycle_gt_disp.pfm"
    write_image(lp, np.ascontiguousarray(left))
    write_image(rp, np.ascontiguousarray(right))
    with atomic_path(gp) as tmp:
        write_pfm(tmp, np.asarray(gt, np.float32))
    return lp, rp, gp


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m frsnet.demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="demo_out", help="output directory (default: demo_out)")
    ap.add_argument("--max-side", type=int, default=640, help="prediction resolution cap (default 640)")
    ap.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    args = ap.parse_args(argv)

    import numpy as np
    import torch

    from frsnet.cli.main import main as frsnet_main
    from frsnet.eval.metrics import compute_metrics
    from frsnet.io.pfm import read_pfm
    from frsnet.weights_io import bundled_weights_path

    out = Path(args.out)
    lp, rp, gp = _write_inputs(out)
    print(f"Middlebury 2014 Motorcycle (scikit-image copy) written to {lp} and {rp}; ground truth {gp}")
    bundled = bundled_weights_path(MODEL)
    trained = bundled is not None
    if trained:
        from frsnet.weights_io import read_metadata

        meta = read_metadata(bundled)
        print(f"Using the bundled {MODEL} weights: {meta.get('steps_total', meta.get('steps', '?'))} training steps on synthetic pairs only "
              "(docs/model-card.md says how far they are trained and how they compare with SGBM).")
    if not trained:
        print(
            f"NOTE: no bundled weights for {MODEL} yet, so the model is UNTRAINED (random weights).\n"
            "      This shows the pipeline end to end; the disparity and its error are meaningless."
        )
        torch.manual_seed(0)  # the same random model every run
    cmd = ["predict", str(lp), str(rp), "-o", str(out), "--model", MODEL,
           "--weights", "default" if trained else "none", "--max-side", str(args.max_side),
           "--device", args.device]
    print("$ frsnet " + " ".join(cmd), flush=True)
    rc = frsnet_main(cmd)
    if rc != 0:
        return rc

    pred = read_pfm(out / "motorcycle_left_disp.pfm")
    gt = read_pfm(gp)
    valid = np.isfinite(gt) & (gt > 0)
    if pred.shape != gt.shape:  # predict scales back to the input size, which is the GT's
        print(f"frsnet demo: prediction {pred.shape} does not match ground truth {gt.shape}", file=sys.stderr)
        return 1
    m = compute_metrics(pred, gt, valid)
    tag = "" if trained else "  (untrained model)"
    print(
        f"Motorcycle vs ground truth ({valid.sum()} of {valid.size} pixels have GT, at {gt.shape[1]}x{gt.shape[0]}): "
        f"EPE {m['epe']:.2f} px, bad-2.0 {m['bad2']:.1f} %{tag}"
    )
    print(f"Outputs in {out}/: motorcycle_left_disp.png (16-bit KITTI), _disp.pfm, _disp_color.png")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
