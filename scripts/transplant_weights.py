"""Give one model the tensors of another where their names and shapes agree (a warm start across models).

``frsnet_aa`` is ``frsnet_aa_fast`` with modulated deformable convolutions in some extractor and head
layers and a wider refinement. A deformable layer keeps the name and shape of the plain convolution's
weight and adds an ``offset_mask`` convolution; with that convolution zero (offsets 0, mask
``2·sigmoid(0) = 1``) it *is* the plain convolution (``frsnet/ops/deform_conv.py``) — where both read with
the same dilation; AANet's deformable aggregation layers use dilation 2 where the fast model's plain ones
use 1, and there the offset convolution's bias is set to the constant offsets that move each tap back to
the plain layer's position (:func:`tap_offsets`). So copying the fast
model's extractor and heads into ``frsnet_aa`` and zeroing every ``offset_mask`` gives an ``frsnet_aa`` whose
extractor and heads compute exactly what the fast model's do; the tensors the donor lacks (here the
refinement) come from the base file.

    python scripts/transplant_weights.py --model frsnet_aa --donor src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --prefixes extractor. heads. --zero offset_mask. --out runs/aa_from_fast.safetensors

With ``--widen`` a donor tensor narrower than the base's (``frsnet_aa``'s refinement has twice
``frsnet_aa_fast``'s channels at every level) is embedded instead of refused, so that the wide model still
computes the narrow one's function: the donor's channels become the first ones of each layer (of each
half, for the ``fuse`` convolutions, whose input is ``cat([x, skip])``; ``frsnet/models/blocks.py``),
their weights from the extra input channels are zero, and the extra output channels keep the base's
weights (non-zero, so that they get gradients and can learn: the next layer's zero weights from them
are what hides them at the start).

    python scripts/transplant_weights.py --model frsnet_aa --donor src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --prefixes extractor. heads. refinement. --zero offset_mask. --widen --out runs/aa_wide.safetensors

The output's metadata record is the donor's — what the copied tensors learnt, and how: recipe, data,
steps, history — with the receiver's model name and configuration and a ``transplant`` entry (base,
donor, prefixes, counts).
Weights are read with safetensors only (nothing is unpickled).
"""
from __future__ import annotations

import argparse
import json
import os

import torch
from safetensors import safe_open

import frsnet
from frsnet.ops.deform_conv import ModulatedDeformConv2d, _pair
from frsnet.weights_io import META_KEY, bundled_weights_path, save_weights


def embed(name: str, base: torch.Tensor, donor: torch.Tensor, transposed: bool = False) -> torch.Tensor:
    """``base`` with the narrower ``donor`` embedded so that the donor's channels compute what they did.

    1-D (BatchNorm parameters and statistics, biases): the first ``len(donor)`` entries are the donor's.
    4-D convolution weights ``(out, in, kh, kw)`` (``(in, out, kh, kw)`` when ``transposed``): the donor's
    output channels are the first ones; their weights are the donor's at the donor's input channels —
    the first ones, or for a ``.fuse.0`` convolution (input ``cat([x, skip])``) the first of each half —
    and zero from every other input channel; the extra output channels keep ``base``'s weights."""
    if base.dim() != donor.dim() or any(d > b for d, b in zip(donor.shape, base.shape)):
        raise ValueError(f"{name}: cannot embed {tuple(donor.shape)} in {tuple(base.shape)}")
    out = base.clone()
    if base.dim() == 1:
        out[: donor.shape[0]] = donor.to(out.dtype)
        return out
    if base.dim() != 4 or base.shape[2:] != donor.shape[2:]:
        raise ValueError(f"{name}: only 1-D tensors and convolution weights of one kernel size widen, "
                         f"got {tuple(donor.shape)} into {tuple(base.shape)}")
    w = out.transpose(0, 1) if transposed else out  # a view as (out, in, kh, kw): writes reach ``out``
    d = (donor.transpose(0, 1) if transposed else donor).to(out.dtype)
    o_f, i_f, i_w = d.shape[0], d.shape[1], w.shape[1]
    if name.endswith(".fuse.0.weight") and i_f % 2 == 0 and i_w % 2 == 0:
        cols = list(range(i_f // 2)) + list(range(i_w // 2, i_w // 2 + i_f // 2))
    else:
        cols = list(range(i_f))
    w[:o_f] = 0
    w[:o_f, cols] = d
    return out


def transplant(base: dict[str, torch.Tensor], donor: dict[str, torch.Tensor], prefixes: list[str],
               zero: list[str], widen: bool = False, transposed: set[str] = frozenset(),
               fixed: dict[str, torch.Tensor] | None = None) -> tuple[dict[str, torch.Tensor], dict[str, int]]:
    """``base`` with each tensor whose name starts with one of ``prefixes`` replaced by ``donor``'s of the
    same name and shape (with ``widen``, a narrower one :func:`embed`-ded; ``transposed``: the names of
    transposed-convolution weights), then each tensor whose name contains one of ``zero`` (and was not
    copied) set to zeros — or to ``fixed[name]`` where given (:func:`tap_offsets`). Returns (tensors, counts of
    copied / widened / zeroed / kept / refused-by-shape)."""
    out, fixed, prefixes = {}, fixed or {}, tuple(prefixes)
    counts = {"copied": 0, "widened": 0, "zeroed": 0, "kept": 0, "shape_differs": 0}
    for k, t in base.items():
        src = donor.get(k)
        if k.startswith(prefixes) and src is not None:
            if src.shape == t.shape:
                out[k] = src.to(t.dtype).clone()
                counts["copied"] += 1
                continue
            if widen:
                out[k] = embed(k, t, src, transposed=k in transposed)
                counts["widened"] += 1
                continue
            counts["shape_differs"] += 1
        if any(z in k for z in zero) and t.is_floating_point():
            out[k] = fixed[k].to(t.dtype).reshape(t.shape) if k in fixed else torch.zeros_like(t)
            counts["zeroed"] += 1
        else:
            out[k] = t.clone()
            counts["kept"] += 1
    return out, counts


def tap_offsets(receiver: torch.nn.Module, donor: torch.nn.Conv2d) -> torch.Tensor:
    """The constant ``offset_mask`` bias ``(3·G·kh·kw,)`` that makes the deformable ``receiver``
    (:class:`~frsnet.ops.deform_conv.ModulatedDeformConv2d`) sample where the plain ``donor`` convolution
    reads: tap ``(i, j)`` at ``−pad + dilation·(i, j)`` of each layer, so the offset is the donor's position
    minus the receiver's (0 where their dilation and padding agree: AANet's deformable layers have
    dilation 2 where the fast model's plain ones have 1); the mask logits stay 0 (mask ``2·sigmoid(0) = 1``)."""
    kh, kw = receiver.kernel_size, receiver.kernel_size
    (pd_y, pd_x), (dd_y, dd_x) = _pair(donor.padding), _pair(donor.dilation)
    pr, dr = receiver.padding, receiver.dilation
    g = receiver.groups
    bias = torch.zeros(3 * g * kh * kw)
    for gi in range(g):
        for i in range(kh):
            for j in range(kw):
                k = gi * kh * kw + i * kw + j
                bias[2 * k] = (-pd_y + dd_y * i) - (-pr + dr * i)
                bias[2 * k + 1] = (-pd_x + dd_x * j) - (-pr + dr * j)
    return bias


def plan_offsets(receiver: torch.nn.Module, donor_model: torch.nn.Module, donor: dict[str, torch.Tensor],
                 zero: list[str]) -> dict[str, torch.Tensor]:
    """``{name: bias}`` for the ``offset_mask`` biases that :func:`transplant` zeroes: :func:`tap_offsets` of
    each deformable layer of ``receiver`` whose donor counterpart (same name in ``donor_model``, weight in
    ``donor``) is a plain convolution."""
    donor_modules = dict(donor_model.named_modules())
    fixed = {}
    for n, m in receiver.named_modules():
        d = donor_modules.get(n)
        key = f"{n}.offset_mask.bias"
        if (isinstance(m, ModulatedDeformConv2d) and isinstance(d, torch.nn.Conv2d) and f"{n}.weight" in donor
                and any(z in key for z in zero)):
            fixed[key] = tap_offsets(m, d)
    return fixed


def transposed_weights(model: torch.nn.Module) -> set[str]:
    """State-dict names of the transposed convolutions' weights of ``model`` (their layout is (in, out, ...))."""
    return {f"{n}.weight" for n, m in model.named_modules() if isinstance(m, torch.nn.ConvTranspose2d)}


def _read(path: str) -> tuple[dict[str, torch.Tensor], dict]:
    """A weights file's tensors and its metadata record (``{}`` if it has none)."""
    with safe_open(path, "pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, json.loads((f.metadata() or {}).get(META_KEY, "{}"))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True, help="the receiving model; its bundled file is the base by default")
    ap.add_argument("--base", help="the receiving model's weights (default: its bundled file)")
    ap.add_argument("--donor", required=True, help="safetensors file of the giving model")
    ap.add_argument("--prefixes", nargs="+", required=True, help="tensor-name prefixes to copy, e.g. extractor. heads.")
    ap.add_argument("--zero", nargs="*", default=[], help="name parts whose tensors become zero, e.g. offset_mask.")
    ap.add_argument("--widen", action="store_true", help="embed narrower donor tensors instead of refusing them")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    base_path = args.base
    if base_path is None:
        base_path = bundled_weights_path(args.model)
        if base_path is None:
            raise SystemExit(f"no bundled weights for {args.model!r}: pass --base")
        base_path = os.path.relpath(base_path)
    base, _ = _read(base_path)
    donor, record = _read(args.donor)
    receiver = frsnet.create_model(args.model)
    donor_model = frsnet.create_model(record.get("model") or args.model)
    fixed = plan_offsets(receiver, donor_model, donor, list(args.zero))
    tensors, counts = transplant(base, donor, list(args.prefixes), list(args.zero), args.widen,
                                 transposed_weights(receiver), fixed)
    counts["offsets_set"] = sum(bool(v.any()) for v in fixed.values())
    receiver.load_state_dict(tensors)
    # the donor's training record; save_weights writes the receiver's model name, config and range
    record = {k: v for k, v in record.items() if k not in ("model", "config", "max_disparity")}
    record["transplant"] = {"base": str(base_path), "donor": str(args.donor), "prefixes": args.prefixes,
                            "zero": args.zero, "widen": args.widen, **counts}
    save_weights(receiver, args.out, record, dtype=None)
    print(f"{args.out}: {counts}")


if __name__ == "__main__":
    main()
