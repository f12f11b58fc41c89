"""Weight EMA: the average against an explicit loop, swapping in and out, and the trainer's use of it."""
import pytest
import torch
from torch import nn

from frsnet.train import trainer as T
from frsnet.train.config import load_config
from frsnet.train.ema import WeightEMA

TINY = __import__("pathlib").Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"


def _net():
    return nn.Sequential(nn.Conv2d(3, 4, 3), nn.BatchNorm2d(4), nn.Conv2d(4, 2, 1))


def test_average_matches_an_explicit_loop_over_every_tensor():
    torch.manual_seed(0)
    net = _net()
    decay = 0.9
    ema = WeightEMA(net, decay)
    # reference in float64, one tensor element at a time
    ref = {k: [float(x) for x in v.detach().double().flatten()] for k, v in net.state_dict().items()
           if v.is_floating_point()}
    for _ in range(5):
        with torch.no_grad():
            for p in net.parameters():
                p.add_(torch.randn_like(p))
            net[1].running_mean.add_(torch.randn(4))
            net[1].num_batches_tracked += 1
        ema.update(net)
        for k, v in net.state_dict().items():
            if not v.is_floating_point():
                continue
            w = v.detach().double().flatten()
            ref[k] = [decay * s + (1 - decay) * float(w[i]) for i, s in enumerate(ref[k])]
    assert ema.updates == 5
    for k, vals in ref.items():
        torch.testing.assert_close(ema.shadow[k].double().flatten(), torch.tensor(vals, dtype=torch.float64),
                                   rtol=1e-5, atol=1e-6)
    assert int(ema.shadow["1.num_batches_tracked"]) == 5  # integers are copied, not averaged


def test_applied_swaps_the_average_in_and_the_weights_back():
    torch.manual_seed(1)
    net = _net()
    ema = WeightEMA(net, 0.5)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(1.0)
    ema.update(net)
    trained = {k: v.clone() for k, v in net.state_dict().items()}
    with ema.applied(net):
        for k, v in net.state_dict().items():
            torch.testing.assert_close(v.float(), ema.shadow[k].float())
        assert not torch.equal(net[0].weight, trained["0.weight"])
    for k, v in net.state_dict().items():
        assert torch.equal(v, trained[k])


def test_state_roundtrip_and_bad_decay():
    net = _net()
    a = WeightEMA(net, 0.9)
    with torch.no_grad():
        net[0].weight.add_(1.0)
    a.update(net)
    b = WeightEMA(_net(), 0.9)
    b.load_state_dict(a.state_dict())
    assert b.updates == 1 and all(torch.equal(a.shadow[k], b.shadow[k]) for k in a.shadow)
    with pytest.raises(ValueError, match="does not match"):
        WeightEMA(nn.Linear(2, 2), 0.9).load_state_dict(a.state_dict())
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match="train.ema"):
            WeightEMA(net, bad)


@pytest.mark.parametrize("bad", ["train.ema=1", "train.ema=-0.5", "train.ema=.nan", "train.ema=yes"])
def test_config_refuses_a_bad_decay(tmp_path, bad):
    with pytest.raises(ValueError, match="train.ema"):
        load_config(TINY, [f"out_dir={tmp_path}", bad])


def _run(out, steps):
    return T.train(load_config(TINY, [f"out_dir={out}", f"train.steps={steps}", "train.ema=0.8",
                                      "train.checkpoint_every=100", "val.name=null", "val.every=0",
                                      "export.snapshots=true", "resume=auto"]))


def test_trainer_exports_the_average_and_resumes_it_exactly(tmp_path):
    from safetensors.torch import load_file

    from frsnet.weights_io import read_metadata

    _run(tmp_path / "ref", 6)
    _run(tmp_path / "run", 3)
    _run(tmp_path / "run", 6)  # resumes at step 3 with the checkpointed average
    name = "frsnet_aa_tiny"
    for folder in ("ref", "run"):
        d = tmp_path / folder
        assert (d / f"{name}_ema.safetensors").is_file() and (d / f"{name}_ema_step0000006.safetensors").is_file()
    meta = read_metadata(tmp_path / "ref" / f"{name}_ema.safetensors")
    assert meta["ema"] == {"decay": 0.8, "updates": 6, "averaged": True} and meta["metrics"] == {}
    assert read_metadata(tmp_path / "ref" / f"{name}.safetensors")["ema"]["averaged"] is False
    ref_ema = load_file(str(tmp_path / "ref" / f"{name}_ema.safetensors"))
    run_ema = load_file(str(tmp_path / "run" / f"{name}_ema.safetensors"))
    trained = load_file(str(tmp_path / "ref" / f"{name}.safetensors"))
    assert all(torch.equal(ref_ema[k], run_ema[k]) for k in ref_ema)  # resume is bit-exact
    assert any(not torch.equal(ref_ema[k], trained[k]) for k in trained if trained[k].is_floating_point())
    ck = T.load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    assert ck["ema"]["updates"] == 6
