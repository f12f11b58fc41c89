"""scripts/average_weights.py (how the bundled soup was made): the mean of the files, integers kept."""
import json

import pytest
import torch
from safetensors.torch import load_file, save_file

from reference_helpers import load_script


def _write(path, seed, steps):
    g = torch.Generator().manual_seed(seed)
    t = {"a.weight": torch.randn(3, 4, generator=g).half(), "a.bias": torch.randn(4, generator=g),
         "bn.num_batches_tracked": torch.tensor(seed, dtype=torch.int64)}
    save_file(t, str(path), metadata={"frsnet": json.dumps({"model": "x", "steps": steps})})
    return t


def test_mean_matches_a_loop_reference_and_records_the_ingredients(tmp_path, monkeypatch):
    mod = load_script("average_weights")
    files = [tmp_path / f"s{i}.safetensors" for i in range(3)]
    tensors = [_write(p, i + 1, 100 * (i + 1)) for i, p in enumerate(files)]
    out = tmp_path / "soup.safetensors"
    monkeypatch.setattr("sys.argv", ["average_weights.py", "--out", str(out), *map(str, files)])
    mod.main()
    soup = load_file(str(out))
    for k in ("a.weight", "a.bias"):
        ref = torch.zeros(tensors[0][k].shape)
        for idx in range(ref.numel()):  # element by element
            ref.view(-1)[idx] = sum(float(t[k].float().view(-1)[idx]) for t in tensors) / 3
        assert soup[k].dtype == tensors[0][k].dtype
        assert torch.allclose(soup[k].float(), ref.to(soup[k].dtype).float(), atol=1e-6)
    assert int(soup["bn.num_batches_tracked"]) == 3  # integers: the last file's
    from frsnet.weights_io import read_metadata

    meta = read_metadata(out)
    assert [x["steps"] for x in meta["soup"]["averaged_from"]] == [100, 200, 300]


def test_refuses_files_with_different_keys(tmp_path):
    mod = load_script("average_weights")
    _write(tmp_path / "a.safetensors", 1, 1)
    save_file({"other": torch.zeros(2)}, str(tmp_path / "b.safetensors"))
    with pytest.raises(SystemExit, match="keys differ"):
        mod.average([tmp_path / "a.safetensors", tmp_path / "b.safetensors"])


def test_union_averages_each_key_over_the_files_that_hold_it(tmp_path):
    mod = load_script("average_weights")
    a = _write(tmp_path / "a.safetensors", 1, 1)
    b = {**_write(tmp_path / "b.safetensors", 2, 2), "new.weight": torch.full((2,), 3.0)}
    save_file(b, str(tmp_path / "b.safetensors"), metadata={"frsnet": json.dumps({"model": "x", "steps": 2})})
    out, _ = mod.average([tmp_path / "a.safetensors", tmp_path / "b.safetensors"], union=True)
    assert torch.equal(out["new.weight"], torch.full((2,), 3.0))  # only b holds it
    assert torch.allclose(out["a.bias"], (a["a.bias"] + b["a.bias"]) / 2)
    with pytest.raises(SystemExit, match="must hold every key"):  # the last file sets the metadata
        mod.average([tmp_path / "b.safetensors", tmp_path / "a.safetensors"], union=True)
