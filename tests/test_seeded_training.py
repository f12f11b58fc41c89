"""Seeded training: corrupted ground-truth seeds, and the trainer starting batches from them."""
import pytest
import torch

from frsnet.train import trainer as T
from frsnet.train.config import load_config
from frsnet.train.loss import MultiScaleLoss
from frsnet.train.seeding import corrupt_seed

from test_trainer import TINY, _rows


def _gt(b=2, h=48, w=64):
    x = torch.linspace(0, 30, w).view(1, 1, 1, w).expand(b, 1, h, w).clone()
    x[:, :, 10:30, 20:40] = 50.0  # a box with sharp edges
    return x


def test_no_corruption_gives_the_ground_truth_with_holes_filled():
    gt = _gt()
    valid = torch.ones_like(gt, dtype=torch.bool)
    valid[0, 0, :5] = False
    g = torch.Generator().manual_seed(0)
    out = corrupt_seed(gt, valid, g, 192.0, max_down=1, scale_error=0.0, noise_px=0.0, outliers=0.0, holes=0)
    assert torch.allclose(out[valid], gt[valid])
    mean = gt[0][valid[0]].mean()
    assert torch.allclose(out[0, 0, :5], mean.expand(5, 64))  # no GT: the sample's mean valid disparity
    assert torch.equal(out[1], gt[1])


def test_corruption_is_bounded_reproducible_and_spoils():
    gt = _gt(b=4)
    kw = dict(max_down=4, scale_error=0.1, noise_px=3.0, outliers=0.2, holes=3)
    a = corrupt_seed(gt, None, torch.Generator().manual_seed(7), 60.0, **kw)
    b = corrupt_seed(gt, None, torch.Generator().manual_seed(7), 60.0, **kw)
    c = corrupt_seed(gt, None, torch.Generator().manual_seed(8), 60.0, **kw)
    assert a.shape == gt.shape and torch.equal(a, b) and not torch.equal(a, c)
    assert float(a.min()) >= 0.0 and float(a.max()) <= 60.0
    err = (a - gt).abs()
    assert float(err.mean()) > 0.5  # spoiled
    assert float((err < 5).float().mean()) > 0.4  # but still a prior: most pixels near the truth


def test_outlier_fraction_is_bounded():
    gt = torch.full((8, 1, 64, 64), 20.0)
    out = corrupt_seed(gt, None, torch.Generator().manual_seed(1), 100.0, max_down=1, scale_error=0.0,
                       noise_px=0.0, outliers=0.1, holes=0)
    changed = (out != 20.0).float().flatten(1).mean(1)
    assert float(changed.max()) <= 0.13 and float(changed.mean()) > 0.01


def test_loss_ignores_overrides_of_skipped_heads_only_when_allowed():
    from frsnet.models.frsnet import Prediction

    preds = [Prediction(torch.zeros(1, 1, 8, 8), 1, "refine", "refine@1")]
    loss = MultiScaleLoss({"head@24": 0.5})
    with pytest.raises(ValueError, match="unknown prediction 'head@24'"):
        loss(preds, torch.ones(1, 1, 8, 8))
    total, parts = loss(preds, torch.ones(1, 1, 8, 8), allow_missing=True)
    assert set(parts) == {"refine@1"} and float(total) > 0


def test_trainer_runs_seeded_batches(tmp_path, monkeypatch):
    import frsnet.train.seeding as S

    calls = []
    real = S.corrupt_seed

    def spy(*a, **k):
        out = real(*a, **k)
        calls.append(tuple(out.shape))
        return out

    monkeypatch.setattr(S, "corrupt_seed", spy)
    cfg = load_config(TINY, [f"out_dir={tmp_path}", "train.steps=6", "train.checkpoint_every=100", "data.length=8",
                             "val.every=0", "seeding.prob=0.5", "loss.weights.head@24=0.5"])
    summary = T.train(cfg)
    assert summary["step"] == 6
    losses = [float(r["loss"]) for r in _rows(tmp_path / "train.csv")]
    assert len(losses) == 6 and all(torch.isfinite(torch.tensor(losses)))
    assert 0 < len(calls) < 6  # about half the batches were seeded


@pytest.mark.parametrize("bad", ["seeding.prob=1.5", "seeding.prob=-0.1", "seeding.max_down=0",
                                 "seeding.noise_px=-1", "seeding.outliers=2", "seeding.init_scale=0",
                                 "seeding.colour=1"])
def test_bad_seeding_config_is_refused(tmp_path, bad):
    with pytest.raises(ValueError, match="seeding"):
        load_config(TINY, [f"out_dir={tmp_path}", bad])


def test_seeding_at_a_scale_the_model_lacks_is_refused(tmp_path):
    cfg = load_config(TINY, [f"out_dir={tmp_path}", "train.steps=1", "val.every=0", "seeding.prob=1",
                             "seeding.init_scale=5"])
    with pytest.raises(ValueError, match="seeding.init_scale must be one of the iCFR scales"):
        T.train(cfg)


class _SpyNet(torch.nn.Module):
    """Stands in for an FRSNet: records its calls; predicts ``20 * mean(left)`` (+ half the seed) at
    factors 4 and 1, in px of the views it was given."""

    pad_multiple = 4

    def __init__(self):
        super().__init__()
        self.calls = []

    def forward(self, left, right, init_disp=None, init_scale=None):
        from frsnet.models.frsnet import Prediction

        self.calls.append((left.clone(), right.clone(), None if init_disp is None else init_disp.clone(), init_scale))
        d = 20.0 * left.mean(1, keepdim=True) + (0.0 if init_disp is None else 0.5 * init_disp)
        coarse = torch.nn.functional.avg_pool2d(d, 4, 4, ceil_mode=True) / 4.0
        return [Prediction(coarse, 4, "head", "head@4"), Prediction(d, 1, "refine", "refine@1")]


def test_two_pass_loss_halves_supervises_and_seeds_like_inference():
    from frsnet.models.passes import half_view
    from frsnet.train.seeding import two_pass_loss

    torch.manual_seed(3)
    b, h, w = 2, 20, 28  # not a multiple of 2 * pad_multiple = 8: the views are padded to 24 x 32 first
    left, right = torch.rand(b, 3, h, w), torch.rand(b, 3, h, w)
    gt = torch.rand(b, 1, h, w) * 30.0
    net, loss_fn = _SpyNet(), MultiScaleLoss({}, max_disp=64.0, gt_resize="area")
    total, preds = two_pass_loss(net, left, right, gt, None, loss_fn, init_scale=4, pass1_weight=0.7,
                                 pad_multiple=net.pad_multiple)
    (l1, r1, s1, _), (l2, r2, s2, sc2) = net.calls
    assert s1 is None and torch.equal(l1, half_view(left, 4)) and torch.equal(r1, half_view(right, 4))
    assert l1.shape[-2:] == (12, 16) and torch.equal(l2, left) and torch.equal(r2, right) and sc2 == 4
    # the seed: the half-size result, bilinearly doubled (explicit loop), cropped, times 2
    d1 = 20.0 * l1.mean(1, keepdim=True)
    ref_seed = torch.zeros(b, 1, h, w)
    for y in range(h):
        for x in range(w):
            sy, sx = min(max((y + 0.5) / 2 - 0.5, 0.0), 11.0), min(max((x + 0.5) / 2 - 0.5, 0.0), 15.0)
            y0, x0 = int(sy), int(sx)
            y1, x1 = min(y0 + 1, 11), min(x0 + 1, 15)
            fy, fx = sy - y0, sx - x0
            v = ((1 - fy) * (1 - fx) * d1[..., y0, x0] + (1 - fy) * fx * d1[..., y0, x1]
                 + fy * (1 - fx) * d1[..., y1, x0] + fy * fx * d1[..., y1, x1])
            ref_seed[..., y, x] = 2.0 * v
    assert torch.allclose(s2, ref_seed, atol=1e-5)
    # the half-size pass's target: mean of each 2x2 block's in-image pixels, halved (explicit loop)
    gt_half = torch.zeros(b, 1, 12, 16)
    valid_half = torch.zeros(b, 1, 12, 16, dtype=torch.bool)
    for y in range(12):
        for x in range(16):
            blk = gt[..., 2 * y : 2 * y + 2, 2 * x : 2 * x + 2]
            if blk.numel():
                gt_half[..., y, x] = blk.flatten(2).mean(2) / 2.0
                valid_half[..., y, x] = True
    from frsnet.models.frsnet import Prediction

    p1 = [Prediction(torch.nn.functional.avg_pool2d(d1, 4, 4, ceil_mode=True) / 4.0, 4, "head", "head@4"),
          Prediction(d1, 1, "refine", "refine@1")]
    loss1, _ = loss_fn(p1, gt_half, valid_half)
    loss2, _ = loss_fn(preds, gt, None)
    assert torch.allclose(total, loss2 + 0.7 * loss1, rtol=1e-5)
    assert torch.allclose(preds[-1].disp, 20.0 * left.mean(1, keepdim=True) + 0.5 * ref_seed, atol=1e-5)


class _ScaledSpy(_SpyNet):
    """The spy with what the inference wrappers ask of an FRSNet: its scales, and in eval mode the
    final map only (as the FRSNet returns)."""

    scales = (4, 1)
    max_disparity = 64.0

    def reach(self, init_scale=None):
        return (-1.0, 1.0)

    def forward(self, left, right, init_disp=None, init_scale=None):
        preds = super().forward(left, right, init_disp, init_scale)
        return preds if self.training else preds[-1].disp


@pytest.mark.parametrize("passes", [3, 4])
def test_multi_pass_loss_runs_the_passes_inference_runs(passes):
    """The batch's passes see the views and seeds MultiPass gives them at inference, and their
    result is MultiPass's."""
    from frsnet.models.passes import MultiPass
    from frsnet.train.seeding import multi_pass_loss

    torch.manual_seed(5)
    b, h, w = 2, 44, 60  # not a multiple of the padding at any level
    left, right = torch.rand(b, 3, h, w), torch.rand(b, 3, h, w)
    gt = torch.rand(b, 1, h, w) * 30.0
    net, loss_fn = _ScaledSpy().train(), MultiScaleLoss({}, max_disp=64.0, gt_resize="area")
    _, preds = multi_pass_loss(net, left, right, gt, None, loss_fn, init_scale=4, passes=passes,
                               pad_multiple=net.pad_multiple)
    train_calls, net.calls = net.calls, []
    ref = MultiPass(net.eval(), passes, grow_above=None, init_scale=4)(left, right)
    assert len(train_calls) == len(net.calls) == passes
    for (l1, r1, s1, c1), (l2, r2, s2, c2) in zip(train_calls, net.calls):
        assert torch.equal(l1, l2) and torch.equal(r1, r2) and c1 == c2
        assert (s1 is None and s2 is None) or torch.allclose(s1, s2, atol=1e-5)
    assert torch.allclose(preds[-1].disp, ref, atol=1e-5)


def test_multi_pass_loss_weights_every_pass_at_its_own_size():
    """Three passes: the loss is ``full + w * (half + w * quarter)``, each against the ground truth
    halved as often as its views (explicit 2x2 block means); two passes equal two_pass_loss."""
    from frsnet.models.frsnet import Prediction
    from frsnet.train.seeding import multi_pass_loss, two_pass_loss

    torch.manual_seed(6)
    b, h, w = 1, 32, 48  # multiples of 4 * pad_multiple = 16: no padding at any level
    left, right = torch.rand(b, 3, h, w), torch.rand(b, 3, h, w)
    gt = torch.rand(b, 1, h, w) * 30.0
    net, loss_fn = _SpyNet(), MultiScaleLoss({}, max_disp=64.0, gt_resize="area")
    total, _ = multi_pass_loss(net, left, right, gt, None, loss_fn, init_scale=4, passes=3, pass1_weight=0.6,
                               pad_multiple=net.pad_multiple)
    calls = net.calls

    def halve(x):
        out = torch.zeros(b, 1, x.shape[-2] // 2, x.shape[-1] // 2)
        for y in range(out.shape[-2]):
            for xx in range(out.shape[-1]):
                out[..., y, xx] = x[..., 2 * y : 2 * y + 2, 2 * xx : 2 * xx + 2].flatten(2).mean(2) / 2.0
        return out

    gts = [halve(halve(gt)), halve(gt), gt]
    losses = []
    for (l, _, s, _), g in zip(calls, gts):
        d = 20.0 * l.mean(1, keepdim=True) + (0.0 if s is None else 0.5 * s)
        p = [Prediction(torch.nn.functional.avg_pool2d(d, 4, 4, ceil_mode=True) / 4.0, 4, "head", "head@4"),
             Prediction(d, 1, "refine", "refine@1")]
        losses.append(loss_fn(p, g, None)[0])
    assert [tuple(c[0].shape[-2:]) for c in calls] == [(8, 12), (16, 24), (32, 48)]
    assert torch.allclose(total, losses[2] + 0.6 * (losses[1] + 0.6 * losses[0]), rtol=1e-5)
    net.calls = []
    a, _ = multi_pass_loss(net, left, right, gt, None, loss_fn, 4, passes=2, pass1_weight=0.6, pad_multiple=4)
    c, _ = two_pass_loss(net, left, right, gt, None, loss_fn, 4, pass1_weight=0.6, pad_multiple=4)
    assert torch.equal(a, c)


def test_trainer_runs_multi_pass_batches(tmp_path, monkeypatch):
    import frsnet.train.seeding as S

    seen = []
    real = S.multi_pass_loss

    def spy(*a, **k):
        seen.append(a[7] if len(a) > 7 else k["passes"])
        return real(*a, **k)

    monkeypatch.setattr(S, "multi_pass_loss", spy)
    cfg = load_config(TINY, [f"out_dir={tmp_path}", "train.steps=2", "train.checkpoint_every=100", "data.length=8",
                             "val.every=0", "seeding.prob=1", "seeding.source=multi_pass", "seeding.passes=3",
                             "data.size=[96,192]"])
    summary = T.train(cfg)
    assert summary["step"] == 2 and seen == [3, 2, 1] * 2  # each batch: 3 passes, recursively
    losses = [float(r["loss"]) for r in _rows(tmp_path / "train.csv")]
    assert len(losses) == 2 and all(torch.isfinite(torch.tensor(losses)))


def test_trainer_runs_two_pass_batches(tmp_path, monkeypatch):
    import frsnet.train.seeding as S

    calls = []
    real = S.two_pass_loss

    def spy(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(S, "two_pass_loss", spy)
    cfg = load_config(TINY, [f"out_dir={tmp_path}", "train.steps=3", "train.checkpoint_every=100", "data.length=8",
                             "val.every=0", "seeding.prob=1", "seeding.source=two_pass",
                             "loss.weights.head@24=0.5"])
    summary = T.train(cfg)
    assert summary["step"] == 3 and len(calls) == 3
    losses = [float(r["loss"]) for r in _rows(tmp_path / "train.csv")]
    assert len(losses) == 3 and all(torch.isfinite(torch.tensor(losses)))


@pytest.mark.parametrize("bad", ["seeding.source=sgbm", "seeding.pass1_weight=-1", "seeding.passes=1"])
def test_bad_two_pass_seeding_config_is_refused(tmp_path, bad):
    with pytest.raises(ValueError, match="seeding"):
        load_config(TINY, [f"out_dir={tmp_path}", bad])
