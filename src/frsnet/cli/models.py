"""``frsnet models``: list the registered models."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("models", help="list registered models")
    p.set_defaults(func=run)


def run(args) -> int:
    import frsnet

    for name in frsnet.list_models():
        m = frsnet.create_model(name)
        n = sum(p.numel() for p in m.parameters())
        dmax = getattr(m, "max_disparity", None)
        print(f"{name:24s} params={n / 1e6:7.3f}M  max_disparity={dmax}")
    return 0
