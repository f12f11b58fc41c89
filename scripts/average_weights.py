"""Average the weights of several snapshots of one run (uniform, fp32 accumulate), keep the last's metadata.

With frozen BatchNorm statistics (``train.freeze_bn``) every snapshot of a run shares the running
statistics, so a plain average of the parameters is a valid model (stochastic weight averaging
without re-estimating BatchNorm). Integer buffers (``num_batches_tracked``) come from the last file.

    python scripts/average_weights.py --out runs/avg.safetensors runs/x/frsnet_aa_fast_step00001{00,50}.safetensors

``--union`` lets the files' keys differ: each tensor is the mean over the files that hold it. For a
soup of files with and without a module that starts as the identity (the guided up-samplers,
``upsample="guided"``): the module's tensors come from the files that trained it. The last file must
hold every key; its metadata (the model's config) is the soup's.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import save_file


def average(paths: list[Path], union: bool = False) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Uniform mean of the floating tensors of ``paths`` (same keys, or with ``union`` the mean over the
    files holding each key); returns (tensors, last metadata)."""
    acc: dict[str, torch.Tensor] = {}
    count: dict[str, int] = {}
    dtypes: dict[str, torch.dtype] = {}
    meta: dict[str, str] = {}
    for p in paths:
        with safe_open(str(p), "pt") as f:
            keys = set(f.keys())
            if acc and keys != set(acc) and not union:
                raise SystemExit(f"{p}: keys differ from {paths[0]}")
            for k in keys:
                t = f.get_tensor(k)
                if t.is_floating_point():
                    dtypes[k] = t.dtype
                    acc[k] = acc[k] + t.float() if k in acc else t.float()
                    count[k] = count.get(k, 0) + 1
                else:
                    acc[k] = t
            meta = dict(f.metadata() or {})
    if union and keys != set(acc):
        raise SystemExit(f"--union: the last file {paths[-1]} must hold every key (its metadata is kept); "
                         f"it lacks {sorted(set(acc) - keys)[:5]}")
    out = {k: (v / count[k]).to(dtypes[k]) if k in dtypes else v for k, v in acc.items()}
    return out, meta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--union", action="store_true",
                    help="keys may differ: each tensor averaged over the files that hold it (last file: all keys)")
    args = ap.parse_args()
    tensors, meta = average(args.paths, union=args.union)
    if "frsnet" in meta:  # record where the average came from
        from frsnet.weights_io import read_metadata

        info = json.loads(meta["frsnet"])
        info["soup"] = {
            "averaged_from": [{"file": str(p), "steps": read_metadata(p).get("steps")} for p in args.paths],
            "note": "uniform average of these snapshots; 'recipe', 'data' and 'steps' are the last one's",
        }
        meta["frsnet"] = json.dumps(info)
    save_file(tensors, str(args.out), metadata=meta)
    print(f"{args.out}: mean of {len(args.paths)} snapshots")


if __name__ == "__main__":
    main()
