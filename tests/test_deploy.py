"""ONNX export and the onnxruntime / OpenVINO backends: equal to torch at several sizes (dynamic
shapes), the metadata contract, and one-line errors for bad files and missing extras."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import frsnet
from frsnet.api import with_passes
from frsnet.cli.main import main
from frsnet.deploy.onnx_export import export_onnx, read_onnx_metadata, size_multiple
from frsnet.deploy.runtimes import OnnxStereo
from frsnet.weights_io import save_weights


def _tiny():
    """The tiny FRSNet with a positive output bias, so the disparity is non-zero and depends on
    every layer (random weights alone give relu(...) = 0 almost everywhere)."""
    torch.manual_seed(0)
    m = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    with torch.no_grad():
        m.refinement.stages[-1].final.bias.add_(5.0)
    return m


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("onnx")
    m = _tiny()
    weights = d / "tiny.safetensors"
    save_weights(m, weights)
    paths = {}
    for passes in (1, 2):
        paths[passes] = d / f"tiny_p{passes}.onnx"
        export_onnx(m, paths[passes], passes=passes, metadata={"frsnet.weights_metadata": {"note": "test"}})
    return m, paths, weights


def _pair(h, w, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g)


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
@pytest.mark.parametrize("passes", [1, 2])
def test_graph_equals_torch_at_two_sizes(exported, backend, passes):
    m, paths, _ = exported
    net = with_passes(m, passes)
    runner = OnnxStereo(paths[passes], backend)
    mult = size_multiple(m, passes)
    for h, w in [(mult, 2 * mult), (150, 260)]:  # the traced size and one that is padded
        left, right = _pair(h, w, seed=h)
        got = runner(left, right)
        ph, pw = (-h) % mult, (-w) % mult  # torch on the same padded pair: the graph's contract
        lp, rp = (F.pad(x, (0, pw, 0, ph), mode="replicate") for x in (left, right))
        with torch.no_grad():
            want = net(lp, rp)[..., :h, :w]
        assert got.shape == (1, 1, h, w)
        assert float(want.abs().mean()) > 1.0  # a real signal, not relu zeros
        torch.testing.assert_close(got, want, atol=1e-3, rtol=1e-4)


def test_metadata_and_uint8_inputs(exported):
    m, paths, _ = exported
    meta = read_onnx_metadata(paths[2])
    assert meta["frsnet.passes"] == "2" and meta["frsnet.size_multiple"] == str(2 * m.pad_multiple)
    assert meta["frsnet.dynamic"] == "true" and '"note": "test"' in meta["frsnet.weights_metadata"]
    runner = OnnxStereo(paths[2])
    u8 = torch.randint(0, 256, (1, 3, 96, 200), dtype=torch.uint8, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(runner(u8, u8), runner(u8.float() / 255, u8.float() / 255))


def test_fixed_graph_refuses_a_larger_pair(exported, tmp_path):
    m, _, _ = exported
    path = tmp_path / "fixed.onnx"
    mult = size_multiple(m, 1)
    export_onnx(m, path, passes=1, size=(mult, mult), dynamic=False)
    runner = OnnxStereo(path)
    assert runner(*_pair(mult - 10, mult - 3)).shape == (1, 1, mult - 10, mult - 3)
    with pytest.raises(ValueError, match="fixed"):
        runner(*_pair(mult, 2 * mult))


def test_cli_export_and_predict_backend(exported, tmp_path, capsys):
    from PIL import Image

    m, _, weights = exported
    onnx_path = tmp_path / "cli.onnx"
    # --edges: the graph ends with the edge propagation that frsnet predict runs (off in export by default)
    rc = main(["export", "--model", "frsnet_aa_fast_tiny", "--weights", str(weights), "-o", str(onnx_path),
               "--edges"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "checked with onnx.checker" in cap.out
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (192, 384, 3), dtype=np.uint8)
    Image.fromarray(img).save(tmp_path / "l.png")
    Image.fromarray(np.roll(img, -3, axis=1)).save(tmp_path / "r.png")
    outs = {}
    for backend in ("torch", "onnxruntime"):
        for extra in ([], ["--no-median"]):
            out = tmp_path / (backend + "".join(extra))
            args = ["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(out), "--npy",
                    "--model", "frsnet_aa_fast_tiny", "--weights", str(weights), "--passes", "2", *extra]
            if backend != "torch":  # the graph runs two passes, as the torch run is told to
                args += ["--backend", backend, "--onnx", str(onnx_path)]
            else:  # the network's own map: the default gated SGBM hybrid runs with --backend torch only
                args += ["--hybrid", "none"]
            assert main(args) == 0, capsys.readouterr().err
            outs[backend, bool(extra)] = np.load(out / "l_disp.npy")
    # up to the occlusion fill (in torch after the graph) the two agree to the runtime's rounding, but for
    # the local search's choices (in the graph): a near-tie of two offsets' scores can go either way
    assert np.mean(np.abs(outs["onnxruntime", True] - outs["torch", True]) > 1e-3) < 0.001
    assert np.mean(np.abs(outs["onnxruntime", True] - outs["torch", True])) < 1e-3
    # the guided median chooses among window values: rounding can pick a neighbour a hair away (and it
    # keeps the search's few flipped pixels)
    assert np.mean(np.abs(outs["onnxruntime", False] - outs["torch", False]) > 0.05) < 0.001
    assert np.mean(np.abs(outs["onnxruntime", False] - outs["torch", False]) > 1e-3) < 0.001


def _one_line_error(capsys, args):
    rc = main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("frsnet: error:"), err
    return err[0]


def test_backend_bad_cases_are_one_line(exported, tmp_path, capsys, monkeypatch):
    from PIL import Image

    _, paths, _ = exported
    img = np.zeros((64, 96, 3), np.uint8)
    Image.fromarray(img).save(tmp_path / "l.png")
    base = ["predict", str(tmp_path / "l.png"), str(tmp_path / "l.png"), "-o", str(tmp_path / "o")]
    assert "no such file" in _one_line_error(capsys, base + ["--backend", "onnxruntime", "--onnx", str(tmp_path / "x.onnx")])
    (tmp_path / "bad.onnx").write_bytes(b"not a graph")
    assert "bad.onnx" in _one_line_error(capsys, base + ["--backend", "onnxruntime", "--onnx", str(tmp_path / "bad.onnx")])
    assert "--backend" in _one_line_error(capsys, base + ["--onnx", str(paths[2])])
    assert "--passes 1" in _one_line_error(capsys, base + ["--backend", "onnxruntime", "--onnx", str(paths[2]),
                                                           "--passes", "1"])
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # the extra is not installed
    assert "frsnet[onnx]" in _one_line_error(capsys, base + ["--backend", "onnxruntime", "--onnx", str(paths[2])])
    monkeypatch.setitem(sys.modules, "openvino", None)
    assert "frsnet[openvino]" in _one_line_error(capsys, base + ["--backend", "openvino", "--onnx", str(paths[2])])
    assert not (tmp_path / "o").exists()


def test_export_refuses_an_output_it_cannot_write_before_tracing(tmp_path, capsys, monkeypatch):
    import os

    import frsnet.deploy.onnx_export as E

    monkeypatch.setattr(E, "export_onnx", lambda *a, **k: pytest.fail("traced before checking the output"))
    ro = tmp_path / "ro"
    ro.mkdir()
    real_access = os.access  # a read-only folder, as a user who is not root sees it (root writes anywhere)
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == ro else real_access(p, mode))
    base = ["export", "--model", "frsnet_aa_fast_tiny", "--weights", "none"]
    assert "is not writable" in _one_line_error(capsys, base + ["-o", str(ro / "m.onnx")])
    assert "does not exist" in _one_line_error(capsys, base + ["-o", str(tmp_path / "nope" / "m.onnx")])
    assert "must end in .onnx" in _one_line_error(capsys, base + ["-o", str(tmp_path / "m.txt")])
