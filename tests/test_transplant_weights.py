"""scripts/transplant_weights.py: an frsnet_aa given frsnet_aa_fast's tensors (deformable offsets zeroed, or
set to move dilated taps back, and a wider refinement embedded) computes what the fast model computes;
tensors outside the prefixes stay the base's."""
import pytest
import torch
from safetensors.torch import load_file

import frsnet
from frsnet.weights_io import read_metadata, save_weights
from reference_helpers import load_script


def _randomised(name, seed, **overrides):
    torch.manual_seed(seed)
    model = frsnet.create_model(name, **overrides)
    with torch.no_grad():  # every tensor random (the offset convolutions start at zero otherwise)
        for t in model.state_dict().values():
            if t.is_floating_point():
                t.copy_(torch.randn_like(t) * 0.1 + (1.0 if t.dim() == 1 else 0.0))
    return model.eval()


def test_deformable_model_with_the_fast_models_tensors_computes_the_same(tmp_path):
    mod = load_script("transplant_weights")
    fast, aa = _randomised("frsnet_aa_fast_tiny", 1), _randomised("frsnet_aa_tiny", 2)
    save_weights(fast, tmp_path / "fast.safetensors", {"recipe": "how the donor was trained"}, dtype=None)
    save_weights(aa, tmp_path / "aa.safetensors", {"recipe": "the base's old recipe"}, dtype=None)
    out = tmp_path / "aa_from_fast.safetensors"
    mod.main(["--model", "frsnet_aa_tiny", "--base", str(tmp_path / "aa.safetensors"), "--donor",
              str(tmp_path / "fast.safetensors"), "--prefixes", "extractor.", "heads.", "refinement.",
              "--zero", "offset_mask.", "--out", str(out)])
    moved = frsnet.create_model("frsnet_aa_tiny", weights=str(out)).eval()
    left, right = torch.rand(1, 3, 48, 96), torch.rand(1, 3, 48, 96)
    with torch.no_grad():
        a, b = fast(left, right), moved(left, right)
    assert torch.allclose(a, b, atol=1e-4), float((a - b).abs().max())
    with torch.no_grad():
        assert (aa(left, right) - a).abs().max() > 1e-2  # the base itself computes something else
    meta = read_metadata(out)  # the donor's training record, the receiver's model
    assert meta["model"] == "frsnet_aa_tiny" and meta["recipe"] == "how the donor was trained"
    record = meta["transplant"]
    assert record["zeroed"] > 0 and record["copied"] > 0 and record["shape_differs"] == 0


def test_tensors_outside_the_prefixes_stay_the_bases(tmp_path):
    mod = load_script("transplant_weights")
    fast, aa = _randomised("frsnet_aa_fast_tiny", 3), _randomised("frsnet_aa_tiny", 4)
    save_weights(fast, tmp_path / "fast.safetensors", dtype=None)
    save_weights(aa, tmp_path / "aa.safetensors", dtype=None)
    out = tmp_path / "t.safetensors"
    mod.main(["--model", "frsnet_aa_tiny", "--base", str(tmp_path / "aa.safetensors"), "--donor",
              str(tmp_path / "fast.safetensors"), "--prefixes", "extractor.", "--zero", "offset_mask.",
              "--out", str(out)])
    got, base, donor = load_file(str(out)), aa.state_dict(), fast.state_dict()
    for k, t in got.items():
        if k.startswith("extractor.") and k in donor:
            assert torch.equal(t, donor[k]), k
        elif "offset_mask." in k and t.is_floating_point():  # offsets 0 or constant, mask logits 0
            assert not (t[-(t.shape[0] // 3):] if k.endswith(".bias") else t).any(), k
        else:
            assert torch.equal(t, base[k]), k


@pytest.mark.parametrize("narrow, wide, overrides", [
    ("frsnet_aa_fast_tiny", "frsnet_aa_tiny", {"refinement_channels": (16, 16, 16, 16, 16)}),
    ("frsnet_aa_fast", "frsnet_aa", {}),  # the real pair: 2x refinement, dilation-2 deformable aggregation
])
def test_a_wider_deformable_model_embeds_the_narrow_one(narrow, wide, overrides):
    """The receiver's refinement twice as wide (as ``frsnet_aa``'s is ``frsnet_aa_fast``'s) and its
    deformable layers of another dilation: after the transplant it computes the narrow model's map."""
    mod = load_script("transplant_weights")
    fast, receiver = _randomised(narrow, 5), _randomised(wide, 6, **overrides)
    donor = fast.state_dict()
    fixed = mod.plan_offsets(receiver, fast, donor, ["offset_mask."])
    tensors, counts = mod.transplant(receiver.state_dict(), donor, ["extractor.", "heads.", "refinement."],
                                     ["offset_mask."], widen=True, transposed=mod.transposed_weights(receiver),
                                     fixed=fixed)
    assert counts["widened"] > 0 and counts["shape_differs"] == 0
    receiver.load_state_dict(tensors)
    left, right = torch.rand(1, 3, 48, 96), torch.rand(1, 3, 48, 96)
    with torch.no_grad():
        a, b = fast(left, right), receiver(left, right)
    assert torch.allclose(a, b, atol=1e-3), float((a - b).abs().max())


def test_tap_offsets_turn_a_dilated_deformable_layer_into_the_plain_one():
    """Against an explicit convolution: a 3x3 deformable layer of dilation 2 (padding 2) with the offsets
    of :func:`tap_offsets` equals a 3x3 convolution of dilation 1 (padding 1) with its weights."""
    mod = load_script("transplant_weights")
    from frsnet.ops.deform_conv import ModulatedDeformConv2d

    torch.manual_seed(7)
    deform = ModulatedDeformConv2d(4, 3, 3, padding=2, dilation=2, groups=2)
    plain = torch.nn.Conv2d(4, 3, 3, padding=1, bias=False)
    with torch.no_grad():
        deform.weight.copy_(plain.weight)
        deform.offset_mask.bias.copy_(mod.tap_offsets(deform, plain))
    x = torch.randn(1, 4, 7, 9)
    ref = torch.zeros(1, 3, 7, 9)  # the plain convolution by loops, zero outside the input
    for o in range(3):
        for y in range(7):
            for xx in range(9):
                acc = 0.0
                for c in range(4):
                    for i in range(3):
                        for j in range(3):
                            yy, xs = y - 1 + i, xx - 1 + j
                            if 0 <= yy < 7 and 0 <= xs < 9:
                                acc += float(plain.weight[o, c, i, j].detach()) * float(x[0, c, yy, xs])
                ref[0, o, y, xx] = acc
    with torch.no_grad():
        assert torch.allclose(deform(x), ref, atol=1e-4)
        assert not torch.allclose(deform.offset_mask.bias, torch.zeros(54))
