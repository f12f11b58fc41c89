import pytest
import torch

import frsnet
from frsnet.weights_io import load_weights, read_metadata, save_weights


def test_round_trip_with_metadata(tmp_path):
    m = frsnet.create_model("frsnet_aa_tiny", num_disp=8)
    path = tmp_path / "w.safetensors"
    save_weights(m, path, {"metrics": {"epe": 1.5}}, dtype=None)
    meta = read_metadata(path)
    assert meta["model"] == "frsnet_aa_tiny" and meta["config"]["num_disp"] == 8
    assert meta["metrics"]["epe"] == 1.5 and meta["max_disparity"] == m.max_disparity
    m2 = frsnet.create_model("frsnet_aa_tiny", weights=str(path))  # settings come from the file
    assert m2.max_disparity == m.max_disparity
    for (k, a), (_, b) in zip(m.state_dict().items(), m2.state_dict().items()):
        torch.testing.assert_close(a, b, msg=k)


def test_fp16_storage_loads_into_fp32(tmp_path):
    m = frsnet.create_model("frsnet_aa_tiny")
    path = tmp_path / "w.safetensors"
    save_weights(m, path)
    m2 = frsnet.create_model(None, weights=str(path))
    w1, w2 = m.state_dict(), m2.state_dict()
    assert all(w2[k].dtype == w1[k].dtype for k in w1)
    k = "extractor.conv_start.0.0.weight"
    torch.testing.assert_close(w2[k], w1[k].half().float())


def test_missing_and_unexpected_keys_are_listed(tmp_path):
    from safetensors.torch import save_file

    m = frsnet.create_model("frsnet_aa_tiny")
    state = {k: v for k, v in m.state_dict().items() if not k.startswith("heads.3.")}
    state["bogus.weight"] = torch.zeros(1)
    path = tmp_path / "bad.safetensors"
    save_file(state, str(path))
    with pytest.raises(ValueError, match=r"missing keys.*heads\.3\..*unexpected keys.*bogus\.weight"):
        load_weights(m, path)


def test_wrong_model_name_is_refused(tmp_path):
    m = frsnet.create_model("frsnet_aa_tiny")
    path = tmp_path / "w.safetensors"
    save_weights(m, path)
    with pytest.raises(ValueError, match="frsnet_aa_tiny"):
        frsnet.create_model("frsnet_aa", weights=str(path))


def test_not_a_weights_file(tmp_path):
    path = tmp_path / "x.safetensors"
    path.write_bytes(b"\x80\x04garbage")
    with pytest.raises(ValueError, match="safetensors"):
        read_metadata(path)
    with pytest.raises(FileNotFoundError):
        read_metadata(tmp_path / "missing.safetensors")


def test_unknown_model():
    with pytest.raises(ValueError, match="unknown model"):
        frsnet.create_model("nope")
