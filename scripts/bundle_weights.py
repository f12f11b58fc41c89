"""Copy trained weights into the package (src/frsnet/weights/<model>.safetensors, fp16) with a complete
metadata record: the trainer's record (recipe, steps, data, validation metrics) plus the training
history, data sources and the model card's measured figures.

    PYTHONPATH=src python scripts/bundle_weights.py --model frsnet_aa --weights runs/X/best.safetensors \
        --card docs/img/model_card.json --history "run1: ..." [--history "run2: ..."] [--history-file FILE]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import frsnet
from frsnet.data.synthetic import _PHOTO_NAMES
from frsnet.weights_io import BUNDLED_DIR, read_metadata, save_weights


def _photo_sources(meta: dict) -> dict:
    """Which photographs the last run textured its pairs with: the fetch_photos cache (its manifest's
    camera photographs, with package and licence) when the run asked for a folder, else skimage's."""
    photos = ((meta.get("data") or {}).get("options") or {}).get("photos")
    if photos:
        from frsnet.data.synthetic.photos import default_photo_dir, folder_files

        root = default_photo_dir() if photos == "auto" else Path(photos)
        manifest = root / "MANIFEST.tsv"
        if manifest.is_file():
            rows = [line.split("\t") for line in manifest.read_text().splitlines()]
            head, rows = rows[0], rows[1:]
            keep = set(folder_files(root))
            col = {k: head.index(k) for k in ("file", "package", "version", "licence")}
            return {
                "photographs": [{k: r[i] for k, i in col.items()} for r in rows if r[0] in keep],
                "photographs_from": "Debian wallpaper packages (camera photographs only), fetched outside the "
                                    "package by scripts/fetch_photos.py; none is bundled here",
            }
    return {"photographs": sorted(_PHOTO_NAMES),
            "photographs_from": "scikit-image's bundled sample images (skimage.data); none is bundled here"}


def _real_sources(meta: dict) -> dict:
    """The real pairs the last run mixed in (``data.real``): the manifest rows (scene, package,
    version; and the teacher for pseudo ground truth) of the fetch_stereo cache for ``auto`` and of
    the pseudo_stereo cache for ``pseudo``, of the teacher_stereo cache for ``teacher``, the folder or
    ``motorcycle`` otherwise."""
    real = (meta.get("data") or {}).get("real")
    if not real:
        return {}
    from frsnet.data.mix import NAMED_SOURCES

    pairs = []
    for src in real.get("sources") or ["auto"]:
        manifest = NAMED_SOURCES[src][0]() / "MANIFEST.tsv" if src in NAMED_SOURCES else None
        if manifest is not None and manifest.is_file():
            rows = [line.split("\t") for line in manifest.read_text().splitlines()]
            head = rows[0]
            col = {k: head.index(k) for k in ("scene", "package", "version", "teacher") if k in head}
            pairs += [{k: r[i] for k, i in col.items()} for r in rows[1:]]
        else:
            pairs.append({"scene": str(src)})
    return {"real_pairs": pairs, "real_pairs_mix": {k: v for k, v in real.items() if k != "sources"},
            "real_pairs_from": "windows of real pairs with ground truth mixed into the synthetic stream "
                               "(frsnet/data/mix.py), fetched outside the package by scripts/fetch_stereo.py "
                               "(ground truth), scripts/pseudo_stereo.py (our teacher's confident pixels) and "
                               "scripts/teacher_stereo.py (a stronger matcher's labels); "
                               "none is bundled here"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", required=True)
    ap.add_argument("--weights", required=True, type=Path)
    ap.add_argument("--card", type=Path, default=None, help="model_card.json from scripts/model_card.py")
    ap.add_argument("--history", action="append", default=[], help="one line per training run (repeatable)")
    ap.add_argument("--history-file", type=Path, default=None,
                    help="a text file with one line per training run (after any --history lines)")
    ap.add_argument("--total-steps", type=int, default=None, help="optimiser steps over all runs of the history")
    ap.add_argument("--pairs-seen", type=int, default=None, help="training pairs over all runs of the history")
    ap.add_argument("--devval", type=Path, default=None,
                    help="JSON of scripts/devval_score.py: its figures for LABEL and SGBM go into the metrics")
    ap.add_argument("--devval-label", default=None, help="the row of --devval that these weights are")
    ap.add_argument("--hardware", default="2 CPU cores (Intel Xeon, AVX-512/AMX-bf16), bf16 autocast, 1 thread per run")
    args = ap.parse_args()
    meta = read_metadata(args.weights)
    if meta.get("model") != args.model:
        raise SystemExit(f"{args.weights} holds {meta.get('model')!r}, not {args.model!r}")
    model = frsnet.create_model(args.model, weights=str(args.weights))
    history = list(args.history)
    if args.history_file is not None:
        history += [ln for ln in args.history_file.read_text().splitlines() if ln.strip()]
    meta["training_history"] = history
    if args.total_steps is not None:
        meta["steps_total"] = args.total_steps
    meta["hardware"] = args.hardware
    meta["data_sources"] = {
        "generator": "frsnet.data.synthetic (procedural layered scenes + single-photo pairs), on the fly",
        **_photo_sources(meta),
        **_real_sources(meta),
        "never_seen": "Middlebury Motorcycle and ../shared/devval (evaluation / validation only)",
    }
    meta["normalization"] = {"mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225], "input": "RGB in [0, 1]"}
    if args.card and args.card.is_file():
        card = json.loads(args.card.read_text())
        measured = {"held_out_synthetic": card["held_out_synthetic"].get(args.model, {}).get("pooled")}
        moto = card["motorcycle"].get(args.model)
        if moto:
            measured["motorcycle"] = moto["pooled"]["all"]
        measured["sgbm_same_run"] = {
            "held_out_synthetic": card["held_out_synthetic"].get("sgbm", {}).get("pooled"),
            "motorcycle": card["motorcycle"].get("sgbm", {}).get("pooled", {}).get("all"),
        }
        meta["metrics"] = {**meta.get("metrics", {}), **measured}
    if args.devval:
        rows = {r["label"]: r for r in json.loads(args.devval.read_text())}
        if args.devval_label not in rows:
            raise SystemExit(f"{args.devval}: no row {args.devval_label!r}; rows: {sorted(rows)}")
        fams = lambda r: {k: {m: v[m] for m in ("epe", "bad2", "bad3", "d1", "pixels")}  # noqa: E731
                          for k, v in r["families"].items()}
        meta["metrics"] = {**meta.get("metrics", {}), "devval": {
            "what": "../shared/devval (30 real pairs; validation only), pooled over valid pixels per family; "
                    "scripts/devval_score.py",
            "this": {"row": args.devval_label, **fams(rows[args.devval_label])},
            "sgbm_same_run": fams(rows["sgbm"]) if "sgbm" in rows else None}}
    if args.pairs_seen is not None:
        meta["pairs_seen_total"] = args.pairs_seen
    meta.pop("model", None)
    meta.pop("config", None)
    dest = BUNDLED_DIR / f"{args.model}.safetensors"
    save_weights(model, dest, meta)
    print(f"wrote {dest} ({dest.stat().st_size / 2**20:.1f} MiB)")


if __name__ == "__main__":
    main()
