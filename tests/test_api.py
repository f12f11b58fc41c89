"""frsnet.predict on numpy / PIL inputs, max_side rescaling, precision, and the memory estimate."""
import numpy as np
import pytest
import torch
from PIL import Image
from torch import nn

import frsnet
from frsnet import api, memory, precision


class ShiftModel(nn.Module):
    """Stand-in network: constant disparity ``value`` px at whatever resolution it is given.

    Records the input size, so tests can see what ``max_side`` did.
    """

    def __init__(self, value=3.0):
        super().__init__()
        self.value = value
        self.scale = nn.Parameter(torch.ones(()))
        self.seen = []

    def forward(self, left, right):
        assert left.shape == right.shape and left.shape[1] == 3
        assert left.dtype == torch.float32 and 0 <= left.min() and left.max() <= 1
        self.seen.append(tuple(left.shape[-2:]))
        b, _, h, w = left.shape
        return self.scale * torch.full((b, 1, h, w), self.value)


def _pair(h=20, w=30):
    rng = np.random.default_rng()
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_numpy_and_pil_inputs_with_a_module():
    left, right = _pair()
    m = ShiftModel(2.5)
    for lft, rgt in [
        (left, right),
        (left.astype(np.uint16) * 257, right.astype(np.uint16) * 257),
        (left / 255.0, right / 255.0),
        (Image.fromarray(left), Image.fromarray(right)),
        (left[..., 0], right[..., 0]),  # grey
        (np.concatenate([left, left[..., :1]], 2), np.concatenate([right, right[..., :1]], 2)),  # RGBA
    ]:
        d = frsnet.predict(lft, rgt, model=m, device="cpu")
        assert d.shape == (20, 30) and d.dtype == np.float32
        np.testing.assert_allclose(d, 2.5)
    assert m.seen == [(20, 30)] * 6


def test_max_side_scales_disparity_back():
    left, right = _pair(40, 100)
    m = ShiftModel(3.0)
    d = frsnet.predict(left, right, model=m, device="cpu", max_side=50)
    assert m.seen == [(20, 50)]
    assert d.shape == (40, 100)
    np.testing.assert_allclose(d, 3.0 * 100 / 50, rtol=1e-6)  # px at full resolution
    frsnet.predict(left, right, model=m, device="cpu", max_side=100)  # already small enough
    assert m.seen[-1] == (40, 100)
    assert api.prediction_size(375, 1242, 640) == (193, 640)


def test_training_mode_restored_and_paths(tmp_path):
    left, right = _pair()
    Image.fromarray(left).save(tmp_path / "l.png")
    Image.fromarray(right).save(tmp_path / "r.png")
    m = ShiftModel().train()
    d = frsnet.predict(tmp_path / "l.png", str(tmp_path / "r.png"), model=m, device="cpu")
    assert d.shape == (20, 30) and m.training


def test_registered_tiny_model_fp32_and_bf16():
    left, right = _pair(24, 40)
    torch.manual_seed(0)
    m = frsnet.create_model("frsnet_aa_tiny")
    d32 = frsnet.predict(left, right, model=m, device="cpu")
    d16 = frsnet.predict(left, right, model=m, device="cpu", precision="bf16")
    assert d32.shape == d16.shape == (24, 40)
    assert d16.dtype == np.float32 and np.isfinite(d16).all()
    d_named = frsnet.predict(left, right, model="frsnet_aa_tiny", weights=None, device="cpu")
    assert d_named.shape == (24, 40) and np.isfinite(d_named).all()


def test_bad_inputs():
    left, right = _pair()
    m = ShiftModel()
    with pytest.raises(ValueError, match="differ in size"):
        frsnet.predict(left, right[:10], model=m, device="cpu")
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        frsnet.predict(left.astype(np.float32), right.astype(np.float32), model=m, device="cpu")
    with pytest.raises(TypeError):
        frsnet.predict(torch.zeros(3, 4, 4), torch.zeros(3, 4, 4), model=m, device="cpu")
    with pytest.raises(ValueError, match="precision"):
        frsnet.predict(left, right, model=m, device="cpu", precision="fp8")
    with pytest.raises(ValueError, match="unknown model"):
        frsnet.predict(left, right, model="no_such_model", weights=None, device="cpu")


def test_memory_check_returns_the_tiling_budget_and_refuses_what_cannot_run(monkeypatch):
    monkeypatch.setattr(memory, "available_memory", lambda device="cpu": 8 * 2**30)  # where check_memory reads it
    host = api.FULL_RES_BYTES_PER_PIXEL * 8000 * 6000
    budget = api.check_memory(8000, 6000, None, "cpu", "big.png")  # too big whole: tiles get the rest
    assert budget == 8 * 2**30 - host
    assert api.model_bytes(8000 * 6000) > budget >= api.model_bytes(api.MIN_TILE_PIXELS)
    assert api.check_memory(8000, 6000, None, "cpu", "big.png", 6 * 2**30) == 6 * 2**30 - host
    with pytest.raises(api.InsufficientMemoryError, match=r"big.png: a 6000x8000 pair needs at least .* tile") as exc:
        api.check_memory(8000, 6000, None, "cpu", "big.png", host + api.model_bytes(api.MIN_TILE_PIXELS) // 2)
    assert "\n" not in str(exc.value)
    with pytest.raises(api.InsufficientMemoryError, match="even decoding"):
        api.check_memory(100_000, 100_000, 640, "cpu", "huge.png")
    assert api.check_memory(40, 60, None, "cpu", "small.png") == 8 * 2**30 - api.FULL_RES_BYTES_PER_PIXEL * 2400
    # a network that cannot be tiled must fit whole: the error suggests a --max-side that does
    with pytest.raises(api.InsufficientMemoryError, match=r"cannot be tiled; try --max-side (\d+)") as exc:
        api.check_whole(8000, 6000, None, budget, "big.png")
    side = int(str(exc.value).rsplit("--max-side ", 1)[1])
    assert 256 <= side < 8000
    api.check_whole(8000, 6000, side, budget, "big.png")


def test_default_passes_two_for_frsnet_one_for_other_networks():
    from frsnet.api import default_passes
    from frsnet.registry import DEFAULT_PASSES

    assert default_passes(ShiftModel(1.0)) == 1
    assert default_passes(frsnet.create_model("frsnet_aa_fast_tiny")) == DEFAULT_PASSES
    with pytest.raises(ValueError, match="seeded iCFR"):
        frsnet.predict(*_pair(), model=ShiftModel(1.0), device="cpu", passes=2)


def test_uint8_images_give_exactly_the_float_result():
    import frsnet

    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (48, 96, 3), dtype=np.uint8)
    right = np.roll(left, -2, axis=1)
    m = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    a = frsnet.predict(left, right, model=m, device="cpu")  # kept uint8 inside
    b = frsnet.predict(left.astype(np.float32) / 255, right.astype(np.float32) / 255, model=m, device="cpu")
    np.testing.assert_array_equal(a, b)


def test_the_split_modules_are_what_the_api_re_exports():
    """frsnet.memory holds the size/budget checks and frsnet.precision the precisions; the names users
    imported from frsnet.api stay the same objects."""
    for name in ("prediction_size", "estimate_peak_bytes", "suggest_max_side", "check_whole", "check_memory"):
        assert getattr(api, name) is getattr(memory, name)
    for name in ("AUTOCAST_DTYPES", "PRECISIONS", "LOW_PRECISIONS", "as_precision", "is_native"):
        assert getattr(api, name) is getattr(precision, name)
    assert api._autocast is precision.autocast
    with precision.autocast(torch.device("cpu"), "bf16"):
        assert torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
    with precision.autocast(torch.device("cpu"), "fp32"):
        assert not torch.is_autocast_enabled("cpu")
    with pytest.raises(ValueError, match="precision must be one of"):
        precision.autocast(torch.device("cpu"), "fp8")
    assert memory.prediction_size(1000, 3000, 600) == (200, 600)
