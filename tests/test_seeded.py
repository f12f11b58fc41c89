"""Seeded iCFR (``init_disp`` / ``init_scale``) and the two-pass wrapper."""
import pytest
import torch
import torch.nn.functional as F

import frsnet
import frsnet.api  # the submodule by name: frsnet/__init__ does not import it
from frsnet.models.passes import TwoPass
from predict_helpers import PassRecorder
from frsnet.models.presets import _TINY, build_frsnet_aa
from frsnet.ops.cost_volume import hypotheses

H, W = 96, 192


def _plain_model():
    """Tiny FRSNet-AA without refinement: its output is the finest iCFR disparity, bilinearly up."""
    torch.manual_seed(0)
    return build_frsnet_aa(**_TINY, refinement=False).eval()


def _zero_heads(model):
    calls = []
    for s, head in model.heads.items():
        orig = head.forward

        def fwd(*a, _orig=orig, _s=s, **k):
            calls.append(int(_s))
            return [r * 0 for r in _orig(*a, **k)]

        head.forward = fwd
    return calls


@pytest.mark.parametrize("init_scale", [24, 12, 3])
def test_ground_truth_seed_with_zero_heads_comes_back(init_scale):
    model = _plain_model()
    calls = _zero_heads(model)
    left, right = torch.rand(2, 3, H, W), torch.rand(2, 3, H, W)
    const = torch.full((2, 1, H, W), 17.0)
    with torch.no_grad():
        out = model(left, right, init_disp=const, init_scale=init_scale)
    assert torch.allclose(out, const, atol=1e-4)
    assert calls and max(calls) == init_scale  # coarser heads skipped
    # a smooth seed comes back up to resizing (area down to the grid, bilinear up again)
    x = torch.arange(W, dtype=torch.float32).view(1, 1, 1, W).expand(2, 1, H, W)
    ramp = 4.0 + 0.1 * x
    with torch.no_grad():
        out = model(left, right, init_disp=ramp, init_scale=init_scale)
    inner = (slice(None), slice(None), slice(init_scale, H - init_scale), slice(init_scale, W - init_scale))
    assert (out - ramp)[inner].abs().max() < 0.1 * init_scale / 2 + 1e-3


def test_seed_at_another_resolution_is_value_scaled():
    model = _plain_model()
    _zero_heads(model)
    left, right = torch.rand(1, 3, H, W), torch.rand(1, 3, H, W)
    half = torch.full((1, 1, H // 2, W // 2), 5.0)  # 5 px at half width = 10 px at full width
    with torch.no_grad():
        out = model(left, right, init_disp=half, init_scale=12)
    assert torch.allclose(out, torch.full_like(out, 10.0), atol=1e-4)


def test_reach_bounds_the_correction():
    """Whatever the heads do, the output stays within reach(init_scale) of the seed."""
    model = _plain_model()
    for head in model.heads.values():  # random, confident heads: push toward the extremes
        for p in head.final.parameters():
            p.data.normal_(0, 5.0)
    for init_scale in (24, 12, 6):
        neg, pos = model.reach(init_scale)
        expected_pos = sum(float(hypotheses(h.num_disp, h.symmetric)[-1]) * int(s)
                           for s, h in model.heads.items() if int(s) <= init_scale)
        assert pos == expected_pos and neg < 0
        seed = torch.full((1, 1, H, W), 30.0)
        with torch.no_grad():
            out = model(torch.rand(1, 3, H, W), torch.rand(1, 3, H, W), init_disp=seed, init_scale=init_scale)
        delta = out - seed
        assert delta.min() >= neg - 1e-3 and delta.max() <= pos + 1e-3
    assert model.reach() == model.reach(max(model.scales))


def test_bad_seeds_are_refused():
    model = _plain_model()
    left, right = torch.rand(1, 3, H, W), torch.rand(1, 3, H, W)
    ok = torch.zeros(1, 1, H, W)
    with pytest.raises(ValueError, match="init_scale"):
        model(left, right, init_disp=ok, init_scale=5)
    with pytest.raises(ValueError, match="init_disp"):
        model(left, right, init_scale=12)
    with pytest.raises(ValueError, match="init_disp"):
        model(left, right, init_disp=torch.zeros(1, 2, H, W), init_scale=12)
    with pytest.raises(ValueError, match="init_disp"):
        model(left, right, init_disp=torch.zeros(2, 1, H, W), init_scale=12)
    with pytest.raises(ValueError, match="NaN"):
        model(left, right, init_disp=torch.full((1, 1, H, W), float("nan")), init_scale=12)


def _halved(views, multiple):
    """The views padded (bottom/right, replicated) to multiples of ``multiple`` and halved (anti-aliased),
    and the map that turns a disparity on them into the full-size seed (up 2x, values x2, cropped)."""
    h, w = views[0].shape[-2:]
    ph, pw = (-h) % multiple, (-w) % multiple
    small = [F.interpolate(F.pad(x, (0, pw, 0, ph), mode="replicate"), size=((h + ph) // 2, (w + pw) // 2),
                           mode="bilinear", align_corners=False, antialias=True).clamp(0, 1) for x in views]

    def seed_of(d):
        return 2 * F.interpolate(d, size=(h + ph, w + pw), mode="bilinear", align_corners=False)[..., :h, :w]

    return small, seed_of


def test_two_pass_is_the_two_calls():
    torch.manual_seed(0)
    model = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    with torch.no_grad():  # a positive output bias: random weights alone give relu(...) = 0 almost everywhere
        model.refinement.stages[-1].final.bias.add_(5.0)
    left, right = torch.rand(1, 3, 70, 130), torch.rand(1, 3, 70, 130)
    tp = TwoPass(model, factor=2, init_scale=12)
    with torch.no_grad():
        out = tp(left, right)
        # the definition: pad to multiples of twice the pad multiple, halve (anti-aliased), predict,
        # up-sample exactly 2x (values x2), crop; then the seeded full-resolution pass
        small, seed_of = _halved((left, right), 2 * model.pad_multiple)
        seed = seed_of(model(*small))
        ref = model(left, right, init_disp=seed, init_scale=12)
    assert float(ref.abs().mean()) > 1.0  # a real signal
    assert out.shape == (1, 1, 70, 130)
    torch.testing.assert_close(out, ref, atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(tp.seed(left, right), seed, atol=1e-5, rtol=1e-5)
    assert tp.max_disparity == 2 * model.max_disparity
    with pytest.raises(ValueError):
        TwoPass(model, factor=1.0)
    with pytest.raises(ValueError):
        TwoPass(model, init_scale=7)


@pytest.mark.parametrize("n", [3, 4])
def test_n_passes_are_n_minus_one_at_half_size_seeding_the_full_one(n):
    from frsnet.models.passes import MultiPass, ThreePass

    torch.manual_seed(0)
    model = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    with torch.no_grad():
        model.refinement.stages[-1].final.bias.add_(5.0)
    size = (100, 130) if n == 3 else (200, 260)  # the first pass at 1/2^(n-1): 25 px >= the coarsest scale
    left, right = torch.rand(1, 3, *size), torch.rand(1, 3, *size)
    net = ThreePass(model, init_scale=12) if n == 3 else MultiPass(model, n, grow_above=None, init_scale=12)
    with torch.no_grad():
        out = net(left, right)
        # the definition: pad to multiples of four times the pad multiple, halve, n - 1 passes there,
        # up-sample exactly 2x (values x2), crop; then the seeded full-resolution pass
        small, seed_of = _halved((left, right), 4 * model.pad_multiple)
        inner = TwoPass(model, factor=2, init_scale=12) if n == 3 else ThreePass(model, init_scale=12, grow_above=None)
        seed = seed_of(inner(*small))
        ref = model(left, right, init_disp=seed, init_scale=12)
    assert float(ref.abs().mean()) > 1.0
    torch.testing.assert_close(out, ref, atol=1e-4, rtol=1e-5)
    assert net.max_disparity == 2 ** (n - 1) * model.max_disparity
    built = frsnet.api.with_passes(model, n)
    assert isinstance(built, ThreePass if n == 3 else MultiPass) and built.passes == n
    with pytest.raises(ValueError, match="factor 2"):
        frsnet.api.with_passes(model, n, factor=3.0)
    for bad in (0, 9, 2.5, True, "three"):
        with pytest.raises(ValueError, match="passes must be"):
            frsnet.api.with_passes(model, bad)
    with pytest.raises(ValueError, match="3 passes or more"):
        MultiPass(model, 2)


def test_passes_grow_by_one_per_doubling_beyond_1536_px():
    from frsnet.models.passes import GROW_ABOVE_PX, passes_for_size

    assert GROW_ABOVE_PX == 1536
    for long, n in ((500, 3), (1536, 3), (1537, 4), (1920, 4), (3072, 4), (3073, 5), (3840, 5), (6144, 5),
                    (7680, 6), (15360, 7)):
        assert passes_for_size(long // 2, long) == n == passes_for_size(long, long // 3), long
    assert passes_for_size(1000, 7680, passes=7) == 7  # never fewer than asked
    assert passes_for_size(1000, 7680, grow_above=None) == 3


@pytest.mark.parametrize("grow_above, expected", [(None, 3), (300, 4), (200, 5), (50, 5)])
def test_three_passes_on_a_large_pair_run_more(grow_above, expected):
    """The default three passes add one per doubling beyond ``grow_above`` (here small, on a 400 x 480 pair;
    at 50 px it would be 7, but a first pass below the coarsest scale does not run: 5): the first pass at
    about 1/2^(n-1) from zero, every later one seeded, the last at full size."""
    from frsnet.models.passes import ThreePass

    model = PassRecorder().eval()
    net = ThreePass(model, grow_above=grow_above)
    disp, seed = net.forward_with_seed(torch.rand(1, 3, 400, 480), torch.rand(1, 3, 400, 480))
    assert net.passes_for(400, 480) == len(model.calls) == expected
    sizes, m = [c[0] for c in model.calls], model.pad_multiple
    expect = [(400, 480)]
    for level in range(expected - 1):  # each level padded to 4x (the innermost: 2x) the pad multiple, halved
        k = (2 if level == expected - 2 else 4) * m
        expect.append(tuple(-(-v // k) * k // 2 for v in expect[-1]))
    assert sizes == expect[::-1]
    assert [seeded for _, seeded in model.calls] == [False] + [True] * (expected - 1)
    # +1 px a pass, each seed twice the half-size result: 1, 3, 7, ... = 2^n - 1
    torch.testing.assert_close(disp, torch.full((1, 1, 400, 480), float(2 ** expected - 1)))


class _Ramp(torch.nn.Module):
    """Stand-in first pass: disparity = its own column index (px of the size it sees)."""

    pad_multiple = 8
    max_disparity = 10.0
    scales = (4,)

    def reach(self, init_scale=None):
        return (-1.0, 1.0)

    def forward(self, left, right, init_disp=None, init_scale=None):
        w = left.shape[-1]
        return torch.arange(w, dtype=torch.float32).expand(left.shape[0], 1, left.shape[-2], w).clone()


def test_two_pass_seed_is_exactly_twice_the_half_pass_for_odd_sizes():
    """No sub-pixel stretch: the half-size column i lies at full-size 2i + 0.5, for any width."""
    tp = TwoPass(_Ramp(), factor=2, init_scale=4)
    for w in (37, 40, 741):
        seed = tp.seed(torch.rand(1, 3, 9, w), torch.rand(1, 3, 9, w))[0, 0, 0]
        x = torch.arange(1, w - 1, dtype=torch.float32)  # bilinear (align_corners=False) of i -> 2 * (x/2 - 1/4)
        torch.testing.assert_close(seed[1:w - 1], x - 0.5)


def test_seeded_with_a_given_source_starts_from_it():
    """With zero heads, Seeded returns its seeder's map (negative values clamped to 0)."""
    from frsnet.models.passes import Seeded

    model = _plain_model()
    calls = _zero_heads(model)
    seeder = lambda left, right: torch.full((left.shape[0], 1, *left.shape[-2:]), 9.0)  # noqa: E731
    with torch.no_grad():
        out = Seeded(model, seeder, init_scale=6)(torch.rand(1, 3, H, W), torch.rand(1, 3, H, W))
    assert torch.allclose(out, torch.full_like(out, 9.0), atol=1e-4) and max(calls) == 6
    with torch.no_grad():
        out = Seeded(model, lambda l, r: torch.full((1, 1, H, W), -5.0))(torch.rand(1, 3, H, W),
                                                                         torch.rand(1, 3, H, W))
    assert torch.allclose(out, torch.zeros_like(out), atol=1e-4)
    with pytest.raises(ValueError):
        Seeded(model, seeder, init_scale=5)


def test_sgbm_seed_runs_end_to_end():
    pytest.importorskip("cv2")
    from frsnet.eval.sgbm import SGBMMatcher
    from frsnet.models.passes import Seeded

    model = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    with torch.no_grad():
        out = Seeded(model, SGBMMatcher(max_disparity=32))(torch.rand(1, 3, 64, 128), torch.rand(1, 3, 64, 128))
    assert out.shape == (1, 1, 64, 128) and torch.isfinite(out).all()


@pytest.mark.parametrize("size,passes", [((40, 60), 1), ((47, 300), 1), ((48, 60), 2), ((95, 300), 2),
                                         ((96, 100), 3), ((384, 96), 3)])
def test_a_reduced_pass_runs_only_where_its_image_covers_the_coarsest_scale(size, passes):
    """Three (or two) passes on a pair whose quarter (half) is narrower than the coarsest iCFR scale
    (24 px) run fewer: 40 x 60 px of random texture with a uniform 3 px disparity came back at 46 px
    from three passes for one texture in eight (its quarter-size pass is 10 x 15 px of image in a
    96 x 96 canvas of padding; test_bundled_model_finds_a_small_uniform_shift)."""
    from frsnet.models.passes import AutoPasses, ThreePass, passes_that_fit

    assert passes_that_fit(PassRecorder(), *size, 3) == passes
    assert passes_that_fit(PassRecorder(), *size, 2) == min(passes, 2)
    left, right = torch.rand(1, 3, *size), torch.rand(1, 3, *size)
    for wrapper, most in ((ThreePass, 3), (TwoPass, 2), (AutoPasses, 2)):
        model = PassRecorder().eval()
        net = wrapper(model)
        disp, seed = net.forward_with_seed(left, right)
        n = min(passes, most)
        assert len(model.calls) == n, (wrapper.__name__, model.calls)
        # the last pass: full size, seeded unless it is the only one (AutoPasses: its 2 px seed is within
        # the one-pass range, so it runs from zero after the half-size pass)
        assert model.calls[-1] == (size, n > 1 and wrapper is not AutoPasses)
        assert not model.calls[0][1] and all(seeded for _, seeded in model.calls[1:-1])  # from zero, then seeded
        assert (seed is None) == (n == 1) and disp.shape == (1, 1, *size)
        if n == 1:
            torch.testing.assert_close(disp, torch.ones(1, 1, *size))
        if wrapper is AutoPasses:
            assert net.last_passes == 1


def test_an_exported_graph_keeps_every_pass(monkeypatch):
    """While tracing (torch.export / ONNX) the wrapper does not branch on the size: all passes run."""
    import frsnet.models.passes as passes_mod
    from frsnet.models.passes import ThreePass

    monkeypatch.setattr(passes_mod, "is_tracing", lambda: True)
    model = PassRecorder().eval()
    ThreePass(model)(torch.rand(1, 3, 40, 60), torch.rand(1, 3, 40, 60))
    assert len(model.calls) == 3


def test_bundled_model_finds_a_small_uniform_shift():
    """End to end on the bundled weights: 40 x 60 random-texture pairs shifted by 3 px (the default
    passes fall back to one). With three passes regardless of size, seed 2 came back at 45.9 px."""
    import numpy as np

    for seed in range(4):
        src = (np.random.default_rng(seed).random((40, 76, 3)) * 255).astype(np.uint8)
        left, right = src[:, 5:65], src[:, 8:68]  # left(x) = right(x - 3)
        disp = np.asarray(frsnet.predict(left, right, hybrid="none"))
        assert abs(float(np.median(disp)) - 3.0) < 0.5, seed


class _Const(torch.nn.Module):
    """Stand-in FRSNet: from zero, a constant ``c`` px of the size it sees; seeded, the seed + 1 px.
    Records each call's (input width, seeded?, init_scale)."""

    pad_multiple = 8
    max_disparity = 100.0
    scales = (8, 4)

    def __init__(self, c):
        super().__init__()
        self.c, self.calls = float(c), []

    def reach(self, init_scale=None):
        return (-1.0, 1.0)

    def forward(self, left, right, init_disp=None, init_scale=None):
        self.calls.append((left.shape[-1], init_disp is not None, init_scale))
        b, _, h, w = left.shape
        if init_disp is None:
            return torch.full((b, 1, h, w), self.c)
        return init_disp + 1.0


@pytest.mark.parametrize("c,passes", [(20.0, 1), (32.0, 1), (33.0, 2), (60.0, 2)])
def test_auto_passes_runs_one_pass_where_the_half_pass_stays_within_range(c, passes):
    """The half-size pass's disparity, doubled, decides: at most 64 px -> the full-size pass from zero
    (one pass); beyond -> seeded at the init scale, exactly as TwoPass."""
    from frsnet.api import with_passes
    from frsnet.models.passes import AutoPasses

    model = _Const(c).eval()
    auto = with_passes(model, "auto")
    assert isinstance(auto, AutoPasses) and auto.one_pass_max == 64.0
    left, right = torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64)
    out = auto(left, right)
    assert auto.last_passes == passes
    assert model.calls[0] == (32, False, None)  # the half-size pass, from zero
    if passes == 1:
        assert model.calls[1] == (64, False, None)
        torch.testing.assert_close(out, torch.full((1, 1, 32, 64), c))
    else:
        assert model.calls[1] == (64, True, auto.init_scale)
        torch.testing.assert_close(out, torch.full((1, 1, 32, 64), 2 * c + 1.0))
        model.calls.clear()
        torch.testing.assert_close(TwoPass(model)(left, right), out)  # what two passes give
    with pytest.raises(ValueError, match="passes"):
        with_passes(model, 9)
    with pytest.raises(ValueError, match="one_pass_max"):
        AutoPasses(model, one_pass_max=0.0)
    with pytest.raises(RuntimeError):
        auto.train()(left, right)
