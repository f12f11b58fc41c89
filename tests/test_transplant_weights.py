"""scripts/transplant_weights.py: an frsnet_aa given frsnet_aa_fast's tensors (deformable offsets zeroed)
computes what the fast model computes; tensors outside the prefixes stay the base's."""
import importlib.util
import json
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import load_file

import frsnet
from frsnet.weights_io import save_weights

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "transplant_weights.py"


def _load():
    spec = importlib.util.spec_from_file_location("transplant_weights", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _randomised(name, seed):
    torch.manual_seed(seed)
    model = frsnet.create_model(name)
    with torch.no_grad():  # every tensor random (the offset convolutions start at zero otherwise)
        for t in model.state_dict().values():
            if t.is_floating_point():
                t.copy_(torch.randn_like(t) * 0.1 + (1.0 if t.dim() == 1 else 0.0))
    return model.eval()


def test_deformable_model_with_the_fast_models_tensors_computes_the_same(tmp_path):
    mod = _load()
    fast, aa = _randomised("frsnet_aa_fast_tiny", 1), _randomised("frsnet_aa_tiny", 2)
    save_weights(fast, tmp_path / "fast.safetensors", dtype=None)
    save_weights(aa, tmp_path / "aa.safetensors", dtype=None)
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
    with safe_open(str(out), "pt") as f:
        record = json.loads(f.metadata()["transplant"])
    assert record["zeroed"] > 0 and record["copied"] > 0 and record["shape_differs"] == 0


def test_tensors_outside_the_prefixes_stay_the_bases(tmp_path):
    mod = _load()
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
        elif "offset_mask." in k and t.is_floating_point():
            assert not t.any(), k
        else:
            assert torch.equal(t, base[k]), k
