"""Give one model the tensors of another where their names and shapes agree (a warm start across models).

``frsnet_aa`` is ``frsnet_aa_fast`` with modulated deformable convolutions in some extractor and head
layers and a wider refinement. A deformable layer keeps the name and shape of the plain convolution's
weight and adds an ``offset_mask`` convolution; with that convolution zero (offsets 0, mask
``2·sigmoid(0) = 1``) it *is* the plain convolution (``frsnet/ops/deform_conv.py``). So copying the fast
model's extractor and heads into ``frsnet_aa`` and zeroing every ``offset_mask`` gives an ``frsnet_aa`` whose
extractor and heads compute exactly what the fast model's do; the tensors the donor lacks (here the
refinement) come from the base file.

    python scripts/transplant_weights.py --model frsnet_aa --donor src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --prefixes extractor. heads. --zero offset_mask. --out runs/aa_from_fast.safetensors

The output keeps the base file's metadata and adds a ``transplant`` record (donor, prefixes, counts).
Weights are read with safetensors only (nothing is unpickled).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import save_file


def transplant(base: dict[str, torch.Tensor], donor: dict[str, torch.Tensor], prefixes: list[str],
               zero: list[str]) -> tuple[dict[str, torch.Tensor], dict[str, int]]:
    """``base`` with each tensor whose name starts with one of ``prefixes`` replaced by ``donor``'s of the
    same name and shape, then each tensor whose name contains one of ``zero`` (and was not copied) set
    to zeros. Returns (tensors, counts of copied / zeroed / kept / refused-by-shape)."""
    out, counts = {}, {"copied": 0, "zeroed": 0, "kept": 0, "shape_differs": 0}
    for k, t in base.items():
        src = donor.get(k)
        if any(k.startswith(p) for p in prefixes) and src is not None:
            if src.shape == t.shape:
                out[k] = src.to(t.dtype).clone()
                counts["copied"] += 1
                continue
            counts["shape_differs"] += 1
        if any(z in k for z in zero) and t.is_floating_point():
            out[k] = torch.zeros_like(t)
            counts["zeroed"] += 1
        else:
            out[k] = t.clone()
            counts["kept"] += 1
    return out, counts


def _read(path: str) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    with safe_open(path, "pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, dict(f.metadata() or {})


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True, help="the receiving model; its bundled file is the base by default")
    ap.add_argument("--base", help="the receiving model's weights (default: its bundled file)")
    ap.add_argument("--donor", required=True, help="safetensors file of the giving model")
    ap.add_argument("--prefixes", nargs="+", required=True, help="tensor-name prefixes to copy, e.g. extractor. heads.")
    ap.add_argument("--zero", nargs="*", default=[], help="name parts whose tensors become zero, e.g. offset_mask.")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    base_path = args.base
    if base_path is None:
        from frsnet.weights_io import bundled_weights_path
        base_path = bundled_weights_path(args.model)
        if base_path is None:
            raise SystemExit(f"no bundled weights for {args.model!r}: pass --base")
        base_path = str(base_path)
    base, meta = _read(base_path)
    donor, _ = _read(args.donor)
    tensors, counts = transplant(base, donor, list(args.prefixes), list(args.zero))
    meta["transplant"] = json.dumps({"base": str(base_path), "donor": str(args.donor), "prefixes": args.prefixes,
                                     "zero": args.zero, **counts})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in tensors.items()}, args.out, metadata=meta)
    print(f"{args.out}: {counts}")


if __name__ == "__main__":
    main()
