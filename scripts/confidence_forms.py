"""Compare a few fixed forms of the confidence terms on the cues dumped by confidence_probe.py --dump.

Each form is a product of per-cue terms (the ranking of WithConfidence's geometric mean); per pair, the
AUC of the bad-3 sparsification curve and the bad-3 of the 50 % most confident pixels, averaged per
family. Validation only: a handful of global forms, nothing per image.

    python scripts/confidence_forms.py runs/confidence_cues.npz
"""
from __future__ import annotations

import sys

import numpy as np

from frsnet.eval.sparsification import auc, curve, error_at_density

FAM = {"opencp_middlebury2005_2006_half": "Middlebury", "kitti": "KITTI", "eth3d": "ETH3D"}


def family(name: str) -> str:
    low = name.lower()
    for k, v in FAM.items():
        if low.startswith(k) or k in low:
            return v
    return "map" if "2001" in low or "map" in low else name.split("/")[0]


def z01(z):
    return (1 + z) / 2


FORMS = {
    "A exp(-p/.05) z01 exp(-ag)": lambda c: np.exp(-c["photo"] / 0.05) * z01(c["zncc"]) * np.exp(-c["agree"]),
    "A+lr": lambda c: np.exp(-c["photo"] / 0.05) * z01(c["zncc"]) * np.exp(-c["agree"]) * np.exp(-c["lr"]),
    "B z01^2": lambda c: np.exp(-c["photo"] / 0.05) * z01(c["zncc"]) ** 2 * np.exp(-c["agree"]),
    "B+lr": lambda c: np.exp(-c["photo"] / 0.05) * z01(c["zncc"]) ** 2 * np.exp(-c["agree"]) * np.exp(-c["lr"]),
    "C gauss 2px": lambda c: np.exp(-c["photo"] / 0.05) * z01(c["zncc"]) * np.exp(-(c["agree"] / 2) ** 2),
    "C+lr": lambda c: np.exp(-c["photo"] / 0.05) * z01(c["zncc"]) * np.exp(-(c["agree"] / 2) ** 2)
    * np.exp(-(c["lr"] / 2) ** 2),
    "D zmax0": lambda c: np.exp(-c["photo"] / 0.05) * np.maximum(c["zncc"], 0.01) * np.exp(-c["agree"]),
    "D+lr": lambda c: np.exp(-c["photo"] / 0.05) * np.maximum(c["zncc"], 0.01) * np.exp(-c["agree"])
    * np.exp(-c["lr"]),
    "lr only": lambda c: np.exp(-c["lr"]),
}


def main() -> None:
    data = np.load(sys.argv[1])
    pairs: dict[str, dict] = {}
    for key in data.files:
        name, cue = key.rsplit("|", 1)
        pairs.setdefault(name, {})[cue] = data[key].astype(np.float64)
    res: dict[str, dict[str, list]] = {}
    for name, c in pairs.items():
        bad = (c["err"] > 3.0) * 100.0
        f = family(name)
        res.setdefault(f, {}).setdefault("random", []).append((bad.mean(), bad.mean()))
        for form, fn in FORMS.items():
            conf = fn(c)
            res[f].setdefault(form, []).append((auc(curve(bad, conf)), error_at_density(bad, conf, 0.5)))
    print("| form | " + " | ".join(f"{f} AUC (ratio) / bad-3@50 %" for f in sorted(res)) + " |")
    print("|---|" + "---|" * len(res))
    for form in ["random", *FORMS]:
        cells = []
        for f in sorted(res):
            a = np.mean([v[0] for v in res[f][form]])
            h = np.mean([v[1] for v in res[f][form]])
            r = a / np.mean([v[0] for v in res[f]["random"]])
            cells.append(f"{a:.2f} ({r:.2f}) / {h:.2f}")
        print(f"| {form} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
