"""SGBMHybrid: SGBM's value where SGBM kept the pixel, the network's elsewhere (explicit reference)."""
import numpy as np
import pytest
import torch
from torch import nn

from frsnet.api import with_hybrid

cv2 = pytest.importorskip("cv2")


class _Ramp(nn.Module):
    """Stand-in network: disparity = column index / 10 px."""

    def forward(self, left, right):
        b, _, h, w = left.shape
        return torch.arange(w, dtype=torch.float32).div(10).expand(b, 1, h, w).clone()


def test_output_is_sgbm_where_kept_and_the_network_elsewhere_for_floats_and_uint8():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (2, 40, 80, 3), dtype=np.uint8)
    left = torch.from_numpy(img).permute(0, 3, 1, 2).contiguous()
    right = torch.roll(left, -4, dims=3)
    hyb = with_hybrid(_Ramp().eval(), "sgbm", 16).eval()
    for lft, rgt in ((left, right), (left.float() / 255, right.float() / 255)):
        with torch.no_grad():
            out = hyb(lft, rgt)
        assert out.shape == (2, 1, 40, 80) and hyb.last_kept.shape == out.shape
        for b in range(2):
            d, invalid = hyb.matcher.compute(left[b], right[b])
            assert invalid.any() and (~invalid).any()
            for y in range(0, 40, 3):
                for x in range(80):
                    want = x / 10 if invalid[y, x] else d[y, x]
                    assert float(out[b, 0, y, x]) == pytest.approx(want), (b, y, x)


def test_bad_method_and_training_mode_are_refused():
    with pytest.raises(ValueError, match="unknown hybrid"):
        with_hybrid(_Ramp(), "census")
    hyb = with_hybrid(_Ramp(), "sgbm", 16).train()
    with pytest.raises(RuntimeError, match="inference wrapper"):
        hyb(torch.zeros(1, 3, 8, 40), torch.zeros(1, 3, 8, 40))


def test_predict_api_with_hybrid_matches_the_wrapper():
    import frsnet

    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (36, 90, 3), dtype=np.uint8)
    right = np.roll(left, -5, axis=1)
    net = _Ramp().eval()
    got = frsnet.predict(left, right, model=net, hybrid="sgbm", hybrid_max_disparity=16)
    hyb = with_hybrid(net, "sgbm", 16)
    with torch.no_grad():
        want = hyb(torch.from_numpy(left).permute(2, 0, 1)[None].float() / 255,
                   torch.from_numpy(right).permute(2, 0, 1)[None].float() / 255)[0, 0].numpy()
    np.testing.assert_allclose(got, want, atol=1e-5)
    with pytest.raises(ValueError, match="hybrid excludes"):
        frsnet.predict(left, right, model=net, hybrid="sgbm", return_confidence=True)


def _textured_pair(seed, h=40, w=96, shift=6):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (1, h, w, 3), dtype=np.uint8)
    left = torch.from_numpy(img).permute(0, 3, 1, 2).float() / 255
    return left, torch.roll(left, -shift, dims=3)  # disparity `shift` everywhere (wrapped band aside)


def test_gated_hybrid_matches_its_rule_pixel_by_pixel():
    from frsnet.eval.sgbm import SGBMMatcher, range_for
    from frsnet.models.confidence import WithConfidence
    from frsnet.models.hybrid import GATE, GatedSGBMHybrid

    left, right = _textured_pair(3)

    class Patchy(nn.Module):
        """Right (6 px) on the left half of the image, wrong (20 px) on the right half."""

        def forward(self, left, right):
            b, _, h, w = left.shape
            return torch.where(torch.arange(w) < w // 2, 6.0, 20.0).expand(b, 1, h, w).clone()

    net = Patchy().eval()
    hyb = GatedSGBMHybrid(net).eval()
    with torch.no_grad():
        out = hyb(left, right)
        d, conf = WithConfidence(net)(left, right)
    s, invalid = SGBMMatcher(max_disparity=range_for(float(d.max()), 96), fill=False).compute(left[0], right[0])
    overruled = 0
    for y in range(40):
        for x in range(96):
            dd, cc = float(d[0, 0, y, x]), float(conf[0, 0, y, x])
            take = (not invalid[y, x]) and abs(dd - s[y, x]) > 3 and cc < GATE
            overruled += take
            assert float(out[0, 0, y, x]) == pytest.approx(s[y, x] if take else dd), (y, x)
            assert bool(hyb.last_overruled[0, 0, y, x]) == take
    assert overruled > 100  # SGBM corrects much of the wrong half
    assert (hyb.last_overruled[0, 0, :, 20:48] == 0).all()  # and leaves the right half alone
    err_before = (d[0, 0, :, 56:90] - 6).abs().gt(3).float().mean()
    err_after = (out[0, 0, :, 56:90] - 6).abs().gt(3).float().mean()
    assert err_after < 0.5 * err_before


def test_gated_hybrid_in_the_api_with_and_without_the_left_right_check():
    import frsnet
    from frsnet.models.hybrid import GatedSGBMHybrid
    from frsnet.models.left_right import LeftRightCheck

    left, right = _textured_pair(4)
    l8 = (left[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    r8 = (right[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    net = _Ramp().eval()
    for lr in (False, True):
        got = frsnet.predict(l8, r8, model=net, hybrid="gated", lr_check=lr)
        hyb = GatedSGBMHybrid(LeftRightCheck(net) if lr else net).eval()
        assert isinstance(hyb.model, LeftRightCheck) == lr
        with torch.no_grad():
            want = hyb(torch.from_numpy(l8).permute(2, 0, 1)[None].float() / 255,
                       torch.from_numpy(r8).permute(2, 0, 1)[None].float() / 255)[0, 0].numpy()
        np.testing.assert_allclose(got, want, atol=1e-5)
    with pytest.raises(ValueError, match="hybrid excludes"):
        frsnet.predict(l8, r8, model=net, hybrid="sgbm", lr_check=True)
    with pytest.raises(ValueError, match="gate must lie"):
        GatedSGBMHybrid(net, gate=1.5)
    with pytest.raises(RuntimeError, match="inference wrapper"):
        GatedSGBMHybrid(net).train()(left, right)


def _tiny_frsnet():
    from frsnet.registry import create_model

    torch.manual_seed(0)
    return create_model("frsnet_aa_fast_tiny", weights=None).eval()


def test_auto_hybrid_is_gated_only_for_an_frsnet_on_a_cpu_with_opencv_and_nothing_excluding_it(monkeypatch):
    from frsnet.models import hybrid as H
    from frsnet.models.passes import TwoPass

    net, cpu = _tiny_frsnet(), torch.device("cpu")
    assert H.resolve_hybrid("auto", cpu, net) == "gated"
    assert H.resolve_hybrid("auto", cpu, TwoPass(net)) == "gated"          # found inside a wrapper
    assert H.resolve_hybrid("auto", torch.device("cuda"), net) is None     # SGBM would dominate a GPU's time
    assert H.resolve_hybrid("auto", cpu, _Ramp()) is None                  # not an FRSNet: its own map
    assert H.resolve_hybrid("auto", cpu, net, excluded=True) is None       # a seed, a confidence, ...
    for given in ("sgbm", "gated"):                                        # explicit choices stay
        assert H.resolve_hybrid(given, torch.device("cuda"), _Ramp()) == given
    assert H.resolve_hybrid("none", cpu, net) is None and H.resolve_hybrid(None, cpu, net) is None
    with pytest.raises(ValueError, match="unknown hybrid"):
        H.resolve_hybrid("census", cpu, net)
    monkeypatch.setattr(H, "opencv_available", lambda: False)
    assert H.resolve_hybrid("auto", cpu, net) is None                      # without OpenCV: the network alone


def test_predict_api_default_is_the_gated_hybrid_on_a_cpu():
    import frsnet

    left, right = _textured_pair(5, h=48, w=96, shift=5)
    l8 = (left[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    r8 = (right[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    net = _tiny_frsnet()  # random weights: unsure nearly everywhere, so SGBM overrules where it is sure
    default = frsnet.predict(l8, r8, model=net, device="cpu")
    gated = frsnet.predict(l8, r8, model=net, device="cpu", hybrid="gated")
    alone = frsnet.predict(l8, r8, model=net, device="cpu", hybrid=None)
    np.testing.assert_array_equal(default, gated)
    assert np.abs(default - alone).max() > 1.0  # the hybrid changed the map
    np.testing.assert_array_equal(frsnet.predict(l8, r8, model=net, device="cpu", hybrid="none"), alone)
    d, conf = frsnet.predict(l8, r8, model=net, device="cpu", return_confidence=True)  # auto steps aside
    np.testing.assert_array_equal(d, alone)
    with pytest.raises(ValueError, match="unknown hybrid"):
        frsnet.predict(l8, r8, model=net, hybrid="census")


def test_gated_hybrid_above_max_pixels_returns_the_network_map():
    from frsnet.models.hybrid import GatedSGBMHybrid

    left, right = _textured_pair(6)  # 40 x 96 = 3840 pixels
    net = _Ramp().eval()
    with torch.no_grad():
        own = net(left, right)
        small = GatedSGBMHybrid(net, max_pixels=40 * 96 - 1)(left, right)
        full = GatedSGBMHybrid(net, max_pixels=40 * 96)
        gated = full(left, right)
    torch.testing.assert_close(small, own, rtol=0, atol=0)
    assert full.last_overruled.any() and not torch.equal(gated, own)  # at the limit the gate still runs
