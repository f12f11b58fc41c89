"""``frsnet models``: list the registered models, which one is the default, and their bundled weights."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("models", help="list registered models and their bundled weights")
    p.set_defaults(func=run)


def weights_summary(name: str) -> str:
    """One phrase on the weights ``--weights default`` gives model ``name``: none, or the bundled
    file's training steps and, where its metadata has them, its real-pair (devval) figures."""
    from frsnet.weights_io import bundled_weights_path, read_metadata

    path = bundled_weights_path(name)
    if path is None:
        return "none bundled (random initialisation: train it, or pass --weights FILE)"
    meta = read_metadata(path)
    steps = meta.get("steps_total") or meta.get("steps")
    text = "bundled" + (f", {int(steps):,} training steps" if steps else "")
    real = (meta.get("metrics") or {}).get("devval", {}).get("this") or {}
    figures = [f"{label} {real[fam][key]:.1f} %" for fam, key, label in
               (("Middlebury", "bad3", "Middlebury bad-3"), ("KITTI", "d1", "KITTI D1"), ("ETH3D", "bad3", "ETH3D bad-3"))
               if isinstance(real.get(fam), dict) and key in real[fam]]
    if figures:
        text += "; devval, the network alone (docs/model-card.md): " + ", ".join(figures)
    else:
        text += "; synthetic validation only (docs/model-card.md)"
    return text


def run(args) -> int:
    import frsnet
    from frsnet.registry import DEFAULT_MODEL

    for name in frsnet.list_models():
        m = frsnet.create_model(name)
        n = sum(p.numel() for p in m.parameters())
        dmax = getattr(m, "max_disparity", None)
        mark = "*" if name == DEFAULT_MODEL else " "
        reach = f"{dmax:g} px" if isinstance(dmax, (int, float)) else "-"
        print(f"{name:16s}{mark} params={n / 1e6:6.3f}M  max_disparity={reach:7s}  {weights_summary(name)}")
    print("* the default (frsnet predict / evaluate without --model); weights: --weights default|none|FILE")
    return 0
