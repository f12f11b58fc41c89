"""Native bf16 inference (frsnet/models/lowp.py) and the float32 glue it relies on (warp, soft-argmin)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import frsnet
from frsnet.api import as_precision, is_native, predict_arrays
from frsnet.cli.main import main
from frsnet.models.fuse import fuse_batchnorm
from frsnet.models.lowp import native_dtype, to_native
from frsnet.ops.regression import soft_argmin
from frsnet.ops.warp import warp


def _tiny(name: str):
    """A tiny FRSNet with a positive output bias, so the disparity is non-zero and depends on every layer."""
    torch.manual_seed(0)
    m = frsnet.create_model(name).eval()
    with torch.no_grad():
        m.refinement.stages[-1].final.bias.add_(5.0)
    fuse_batchnorm(m)
    return m


def _pair(h: int = 48, w: int = 96, shift: int = 4):
    g = torch.Generator().manual_seed(1)
    base = torch.rand(1, 3, h, w + shift, generator=g)
    return base[..., shift:].contiguous(), base[..., :w].contiguous()


def test_warp_samples_bf16_features_at_float32_positions():
    """A bf16 column index is not exact past 256: the warp must place samples in float32 and return the
    input's dtype. Reference: the same bf16 values warped in float32, then rounded to bf16."""
    g = torch.Generator().manual_seed(2)
    feat = torch.randn(1, 4, 6, 700, generator=g).bfloat16()
    disp = torch.rand(1, 1, 6, 700, generator=g) * 20
    out, valid = warp(feat, disp)
    ref, ref_valid = warp(feat.float(), disp)
    assert out.dtype == valid.dtype == torch.bfloat16
    assert torch.equal(out, ref.bfloat16()) and torch.equal(valid, ref_valid.bfloat16())
    # explicit loop at a few columns past 512 (bilinear along the row)
    for x in (513, 600, 699):
        xs = x - float(disp[0, 0, 3, x])
        x0 = int(np.floor(xs))
        if 0 <= x0 < 699:
            a = xs - x0
            want = (1 - a) * feat[0, :, 3, x0].float() + a * feat[0, :, 3, x0 + 1].float()
            torch.testing.assert_close(out[0, :, 3, x].float(), want, atol=2e-2, rtol=1e-2)


def test_soft_argmin_of_bf16_volume_is_float32():
    g = torch.Generator().manual_seed(3)
    vol = torch.randn(2, 64, 5, 7, generator=g).bfloat16()
    out = soft_argmin(vol, symmetric=False)
    assert out.dtype == torch.float32
    torch.testing.assert_close(out, soft_argmin(vol.float(), symmetric=False))
    # explicit expectation over 0 ... 63
    p = torch.softmax(vol.float()[0, :, 2, 3], dim=0)
    assert abs(float((p * torch.arange(64.0)).sum()) - float(out[0, 0, 2, 3])) < 1e-4


@pytest.mark.parametrize("name", ["frsnet_aa_fast_tiny", "frsnet_aa_tiny"])
def test_native_model_within_tolerance_of_fp32(name):
    m = _tiny(name)
    left, right = _pair()
    with torch.no_grad():
        ref = m(left, right)
    n = to_native(m)
    assert n is m and native_dtype(m) == torch.bfloat16
    layers = [x for x in m.modules() if isinstance(getattr(x, "weight", None), torch.nn.Parameter)]
    assert layers and all(x.weight.dtype == torch.bfloat16 for x in layers)
    assert m.mean.dtype == m.std.dtype == torch.float32  # the input normalisation stays float32
    with torch.no_grad():
        out = m(left, right)
    assert out.dtype == torch.float32 and out.shape == ref.shape
    assert float(ref.abs().mean()) > 1.0  # a non-trivial map
    # stated tolerance: bf16 keeps ~3 significant digits; a few tenths of a pixel on a ~5 px map
    assert float((out - ref).abs().mean()) < 0.25
    assert to_native(m) is m  # idempotent
    with pytest.raises(ValueError, match="already native"):
        to_native(m, torch.float16)


def test_to_native_refuses_float32():
    with pytest.raises(ValueError, match="bf16 or fp16"):
        to_native(torch.nn.Conv2d(1, 1, 1), torch.float32)


def test_predict_native_copies_a_passed_module_and_predict_arrays_checks():
    m = _tiny("frsnet_aa_fast_tiny")
    left, right = (x[0].permute(1, 2, 0).numpy() for x in _pair())
    d32 = frsnet.predict(left, right, model=m, device="cpu", hybrid=None, passes=1)
    dn = frsnet.predict(left, right, model=m, device="cpu", hybrid=None, passes=1, precision="bf16-native")
    assert next(m.parameters()).dtype == torch.float32 and not is_native(m)  # the caller's module as it was
    assert dn.dtype == np.float32 and dn.shape == d32.shape
    assert np.abs(dn - d32).mean() < 0.25
    with pytest.raises(ValueError, match="to_native"):
        predict_arrays(m, left, right, "cpu", "bf16-native")
    n = as_precision(m, "bf16-native")
    assert is_native(n) and as_precision(n, "bf16-native") is n and as_precision(n, "fp32") is n
    np.testing.assert_allclose(predict_arrays(n, left, right, "cpu", "bf16-native"), dn, atol=1e-5)


def test_cli_native_on_an_onnx_backend_is_a_one_line_error(tmp_path, capsys):
    left, right = (x[0].permute(1, 2, 0).numpy() for x in _pair())
    from PIL import Image

    for name, a in (("l.png", left), ("r.png", right)):
        Image.fromarray((a * 255).astype(np.uint8)).save(tmp_path / name)
    rc = main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(tmp_path / "out"),
               "--backend", "onnxruntime", "--precision", "bf16-native"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "bf16-native" in err[0]


def test_as_precision_puts_low_precision_models_in_channels_last():
    m = _tiny("frsnet_aa_fast_tiny")
    convs = [x for x in m.modules() if isinstance(x, torch.nn.Conv2d) and x.weight.shape[-1] > 1]
    assert as_precision(m, "fp32") is m and not convs[0].weight.is_contiguous(memory_format=torch.channels_last)
    left, right = _pair()
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        ref = m(left, right)
    as_precision(m, "bf16")
    assert all(c.weight.is_contiguous(memory_format=torch.channels_last) for c in convs)
    assert not is_native(m) and m.mean.dtype == torch.float32
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        out = m(left, right)
    assert float((out - ref).abs().mean()) < 0.05  # the same computation in another layout
