"""BatchNorm re-estimation against an explicit per-channel loop over the captured inputs."""
import copy

import pytest
import torch
from torch import nn

from frsnet.train.batchnorm import recalibrate_batchnorm


class _Pair(nn.Module):  # takes (left, right) like the networks
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(6, 5, 3), nn.BatchNorm2d(5), nn.ReLU(), nn.Conv2d(5, 3, 1),
                                 nn.BatchNorm2d(3))

    def forward(self, left, right):
        return self.net(torch.cat([left, right], 1))


def _reference(model, batches):
    """Per BatchNorm: mean over batches of its input's channel means / unbiased variances (loops)."""
    model = copy.deepcopy(model).train()  # training mode: each BN normalises with its batch statistics
    seen = {}
    for name, m in model.named_modules():
        if isinstance(m, nn.BatchNorm2d):
            m.register_forward_pre_hook(lambda mod, args, name=name: seen.setdefault(name, []).append(args[0].clone()))
    with torch.no_grad():
        for b in batches:
            model(b["left"], b["right"])
    out = {}
    for name, xs in seen.items():
        c = xs[0].shape[1]
        mean, var = [0.0] * c, [0.0] * c
        for x in xs:
            for ch in range(c):
                v = [float(t) for t in x[:, ch].double().flatten()]
                mu = sum(v) / len(v)
                mean[ch] += mu / len(xs)
                var[ch] += sum((t - mu) ** 2 for t in v) / (len(v) - 1) / len(xs)
        out[name] = (torch.tensor(mean), torch.tensor(var))
    return out


def test_running_statistics_become_the_mean_over_batches():
    torch.manual_seed(0)
    model = _Pair().eval()
    batches = [{"left": torch.randn(2, 3, 7, 9) * (1 + i), "right": torch.randn(2, 3, 7, 9) + i} for i in range(5)]
    ref = _reference(model, batches[:4])
    weights = {k: v.clone() for k, v in model.named_parameters()}
    used = recalibrate_batchnorm(model, iter(batches), 4)
    assert used == 4 and not model.training  # the mode it was in
    for name, (mean, var) in ref.items():
        bn = model.get_submodule(name)
        torch.testing.assert_close(bn.running_mean.double(), mean.double(), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(bn.running_var.double(), var.double(), rtol=1e-5, atol=1e-6)
        assert bn.momentum == 0.1  # restored
    assert all(torch.equal(v, weights[k]) for k, v in model.named_parameters())  # nothing else changed


def test_custom_forward_and_errors():
    model = _Pair()
    calls = []

    def fwd(net, b, i):
        calls.append(i)
        return net(b["left"], b["right"])

    batches = [{"left": torch.randn(1, 3, 5, 5), "right": torch.randn(1, 3, 5, 5)} for _ in range(2)]
    assert recalibrate_batchnorm(model, batches, 2, forward=fwd) == 2 and calls == [0, 1]
    assert model.training
    with pytest.raises(ValueError, match="gave 2 batches, 3"):
        recalibrate_batchnorm(model, batches, 3)
    with pytest.raises(ValueError, match="at least one"):
        recalibrate_batchnorm(model, batches, 0)
    assert recalibrate_batchnorm(nn.Conv2d(1, 1, 1), batches, 1) == 0  # no BatchNorm: nothing to do


def test_frozen_batchnorm_normalises_with_running_statistics_and_still_learns():
    from frsnet.train.batchnorm import freeze_batchnorm

    torch.manual_seed(2)
    model = _Pair()
    bn = model.net[1]
    bn.running_mean.uniform_(-1, 1)
    bn.running_var.uniform_(0.5, 2)
    left, right = torch.randn(2, 3, 6, 6), torch.randn(2, 3, 6, 6)
    expected = model.eval()(left, right)
    assert freeze_batchnorm(model) == 2 and freeze_batchnorm(model) == 0  # idempotent
    model.train()
    assert model.training and not bn.training and isinstance(bn, nn.BatchNorm2d)
    stats = bn.running_mean.clone(), bn.running_var.clone()
    out = model(left, right)
    torch.testing.assert_close(out, expected)  # training forward == inference forward
    out.square().mean().backward()
    assert bn.weight.grad is not None and bn.weight.grad.abs().sum() > 0
    assert torch.equal(bn.running_mean, stats[0]) and torch.equal(bn.running_var, stats[1])
    assert set(model.state_dict()) == set(_Pair().state_dict())  # exported keys unchanged


def test_trainer_with_frozen_batchnorm_keeps_the_initial_statistics(tmp_path):
    from safetensors.torch import load_file

    from frsnet.registry import create_model
    from frsnet.train import trainer as T
    from frsnet.train.config import load_config
    from frsnet.weights_io import save_weights

    tiny = __import__("pathlib").Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"
    init = tmp_path / "init.safetensors"
    torch.manual_seed(3)
    m = create_model("frsnet_aa_tiny")
    for mod in m.modules():
        if isinstance(mod, nn.BatchNorm2d):
            mod.running_var.uniform_(0.5, 2)
    save_weights(m, init, dtype=None)
    T.train(load_config(tiny, [f"out_dir={tmp_path / 'run'}", "train.steps=3", "train.freeze_bn=true",
                               f"init_weights={init}", "val.name=null", "val.every=0"]))
    before, after = load_file(str(init)), load_file(str(tmp_path / "run" / "frsnet_aa_tiny.safetensors"))
    running = [k for k in before if k.endswith("running_var")]
    assert running and all(torch.allclose(before[k].half().float(), after[k].float()) for k in running)
    learned = [k for k in before if k.endswith(".weight") and before[k].dim() == 4]
    assert any(not torch.allclose(before[k].half().float(), after[k].float()) for k in learned)
    with pytest.raises(ValueError, match="train.freeze_bn"):
        load_config(tiny, [f"out_dir={tmp_path}", "train.freeze_bn=maybe"])


def test_recalibration_loader_is_fixed_and_evenly_spaced():
    from frsnet.train.batchnorm import recalibration_loader

    data = [{"i": torch.tensor(i)} for i in range(10)]
    loader = recalibration_loader(data, 2, 2)
    got = [b["i"].tolist() for b in loader]
    assert got == [[0, 2], [5, 7]] == [b["i"].tolist() for b in loader]  # i * 10 // 4 for i < 4; same twice
    assert sum(len(b["i"]) for b in recalibration_loader(data, 50, 4)) == 10  # never more than the set


def test_trainer_recalibrate_bn_validates_and_exports_the_mean_statistics_and_leaves_training_alone(tmp_path):
    """``train.recalibrate_bn``: val.csv and the exported file are those of a copy re-estimated over the
    fixed training batches; the training itself (its checkpoint) is bit-identical to a run without."""
    import csv

    from safetensors.torch import load_file

    from frsnet.registry import create_model
    from frsnet.train import trainer as T
    from frsnet.train.batchnorm import recalibration_loader
    from frsnet.train.checkpoint import load_checkpoint
    from frsnet.train.config import load_config
    from frsnet.train.data import build_data, collate

    tiny = __import__("pathlib").Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"
    common = ["train.steps=2", "val.every=1", "train.checkpoint_every=1"]
    plain, recal = tmp_path / "plain", tmp_path / "recal"
    T.train(load_config(tiny, [f"out_dir={plain}", *common]))
    cfg = load_config(tiny, [f"out_dir={recal}", *common, "train.recalibrate_bn=2"])
    T.train(cfg)
    a, b = (load_checkpoint(p / "checkpoints" / "last.pt")["model"] for p in (plain, recal))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # training untouched

    model = create_model("frsnet_aa_tiny")
    model.load_state_dict(b)
    reference = copy.deepcopy(model)
    train_set = build_data(cfg["data"], train=True)
    recalibrate_batchnorm(reference, recalibration_loader(train_set, 2, 2, collate), 2)
    exported = load_file(str(recal / "frsnet_aa_tiny.safetensors"))
    ref_sd = reference.state_dict()
    running = [k for k in ref_sd if k.endswith(("running_mean", "running_var"))]
    assert running
    for k in running:
        assert torch.allclose(exported[k].float(), ref_sd[k].half().float(), rtol=1e-3, atol=1e-4), k
    assert any(not torch.allclose(ref_sd[k], b[k]) for k in running)  # the file's statistics are not training's
    from frsnet.weights_io import read_metadata

    assert read_metadata(recal / "frsnet_aa_tiny.safetensors")["bn_recalibrated"] == {"batches": 2, "batch_size": 2}
    assert "bn_recalibrated" not in read_metadata(plain / "frsnet_aa_tiny.safetensors")
    with open(recal / "val.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    from torch.utils.data import DataLoader

    from frsnet.train.validation import validate

    val = DataLoader(build_data(cfg["val"], train=False), batch_size=int(cfg["val"]["batch_size"]), collate_fn=collate)
    expected = validate(reference, val, torch.device("cpu"), None, cfg["loss"]["max_disp"] or float(model.max_disparity))
    assert float(last["epe"]) == pytest.approx(expected["epe"], rel=1e-5)

    with pytest.raises(ValueError, match="recalibrate_bn"):
        load_config(tiny, [f"out_dir={tmp_path}", "train.recalibrate_bn=2", "train.freeze_bn=true"])
    with pytest.raises(ValueError, match="recalibrate_bn"):
        load_config(tiny, [f"out_dir={tmp_path}", "train.recalibrate_bn=-1"])
