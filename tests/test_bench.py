"""Benchmark machinery (frsnet.bench.profile, frsnet bench): fields, OOM handling, FLOP counting.

No test asserts a time; models are the tiny variants at tiny sizes.
"""
import json
import sys

import pytest
import torch
from torch import nn

from frsnet.bench import profile
from frsnet.bench import report as bench_report
from frsnet.bench.profile import CASE_FIELDS, count_flops, measure_case, parse_resolution
from frsnet.cli.main import main
from frsnet.models.frsnet import FRSNet

TINY_SPEC = dict(model="frsnet_aa_tiny", resolution="tiny", height=24, width=40, device="cpu", precision="fp32",
                 runs=2, warmup=1, threads=1)


def test_parse_resolution():
    assert parse_resolution("kitti") == ("kitti", 384, 1248)
    assert parse_resolution("6K") == ("6k", 3240, 6144)
    assert parse_resolution("100x200") == ("100x200", 100, 200)
    for bad in ("", "12", "0x5", "axb", "fullhd"):
        with pytest.raises(ValueError, match="bad resolution"):
            parse_resolution(bad)


def test_flops_of_one_convolution_equal_the_hand_count():
    conv = nn.Conv2d(4, 6, 3, stride=2, padding=1, bias=False)
    x = torch.rand(1, 4, 9, 11)
    # Output 5×6; each output value is 4·3·3 multiply-adds; FLOPs = 2 × MACs.
    assert count_flops(conv, (x,)) == 2 * (6 * 5 * 6) * (4 * 3 * 3)
    lin = nn.Linear(7, 3)
    assert count_flops(lin, (torch.rand(5, 7),)) == 2 * 5 * 7 * 3


def test_meta_flop_count_equals_a_real_forward():
    import frsnet

    model = frsnet.create_model("aanet_tiny").eval()
    x = torch.rand(1, 3, 30, 50)
    assert profile.count_model_flops("aanet_tiny", 30, 50) == count_flops(model, (x, x)) > 0


def test_measure_case_returns_every_field():
    rec = measure_case(TINY_SPEC)
    assert set(rec) == set(CASE_FIELDS)
    assert rec["status"] == "ok", rec["error"]
    assert rec["params"] > 0 and rec["flops"] > 0
    assert rec["latency_s"] > 0 and len(rec["latencies_s"]) == 2
    assert rec["d_cv"] == [4, 4, 4, 4] and rec["max_disparity"] == 90
    assert rec["megapixels"] == pytest.approx(24 * 40 / 1e6, abs=1e-4)


def test_isolated_case_measures_child_memory():
    rec = profile.run_case_isolated({**TINY_SPEC, "model": "aanet_tiny", "runs": 1, "warmup": 0})
    assert rec["status"] == "ok", rec["error"]
    assert rec["peak_mem_bytes"] > 0 and rec["peak_rss_bytes"] >= rec["peak_mem_bytes"]
    assert set(rec) == set(CASE_FIELDS)


@pytest.mark.parametrize("exc", [torch.OutOfMemoryError("CUDA out of memory"), MemoryError(),
                                 RuntimeError("[enforce fail] DefaultCPUAllocator: can't allocate memory")])
def test_injected_out_of_memory_is_recorded_as_oom(monkeypatch, exc):
    def boom(self, left, right):
        raise exc

    monkeypatch.setattr(FRSNet, "forward", boom)
    rec = measure_case(TINY_SPEC)
    assert rec["status"] == "OOM"
    assert rec["latency_s"] is None and rec["params"] > 0
    assert set(rec) == set(CASE_FIELDS)


def test_other_errors_are_recorded_not_raised(monkeypatch):
    def broken(self, left, right):
        raise ValueError("broken")

    monkeypatch.setattr(FRSNet, "forward", broken)
    rec = measure_case(TINY_SPEC)
    assert rec["status"] == "error" and "broken" in rec["error"]


def test_child_over_its_memory_limit_is_oom():
    # 64 MiB of extra address space cannot hold a 1200×1600 forward (the input pair alone is 46 MB).
    spec = {**TINY_SPEC, "height": 1200, "width": 1600, "runs": 1, "warmup": 0, "count_flops": False,
            "mem_limit_bytes": 64 << 20}
    rec = profile.run_case_isolated(spec)
    assert rec["status"] == "OOM", rec["error"]


def test_run_benchmark_estimate_skips_and_writes_outputs(monkeypatch, tmp_path):
    # Pretend almost no RAM is free: the first size runs, the larger one is pre-estimated as OOM.
    monkeypatch.setattr(profile, "available_memory_bytes", lambda: 1)
    report = profile.run_benchmark(["frsnet_aa_tiny", "aanet_tiny"], ["24x40", "48x80"], runs=1, warmup=0,
                                   threads=1, isolate=False, log=None)
    status = {(c["model"], c["resolution"]): c["status"] for c in report["cases"]}
    assert status[("frsnet_aa_tiny", "24x40")] == "ok" and status[("aanet_tiny", "24x40")] == "ok"
    assert status[("frsnet_aa_tiny", "48x80")] == "OOM" and status[("aanet_tiny", "48x80")] == "OOM"
    skipped = [c for c in report["cases"] if c["status"] == "OOM"]
    assert all(c["flops"] > 0 and "estimated" in c["error"] for c in skipped)
    ratios = {r["resolution"]: r for r in report["ratios"]}
    assert ratios["24x40"]["a"] == "frsnet_aa_tiny" and ratios["24x40"]["time"] > 0
    assert ratios["48x80"]["time"] is None and ratios["48x80"]["flops"] > 0
    paths = bench_report.write_outputs(report, tmp_path)
    data = json.loads((tmp_path / "bench-cpu-fp32.json").read_text())
    assert len(data["cases"]) == 4
    md = (tmp_path / "bench-cpu-fp32.md").read_text()
    assert "| Method | Resolution |" in md and "OOM" in md and "frsnet_aa_tiny / aanet_tiny" in md
    assert paths["plot"].endswith(".png") and (tmp_path / "bench-cpu-fp32.png").stat().st_size > 0


def test_growth_plot_without_matplotlib_says_why(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # ``import matplotlib`` now raises ImportError
    assert bench_report.plot_growth({"meta": {}, "cases": []}, tmp_path / "growth.png") is False
    assert not (tmp_path / "growth.png").exists()
    assert "matplotlib is not installed" in capsys.readouterr().err


def test_cli_bench_runs_and_rejects_bad_input(tmp_path, capsys):
    assert main(["bench", "--models", "aanet_tiny", "--resolutions", "24x40", "--device", "cpu", "--runs", "1",
                 "--warmup", "0", "--threads", "1", "--in-process", "-o", str(tmp_path)]) == 0
    assert (tmp_path / "bench-cpu-fp32.json").exists() and (tmp_path / "bench-cpu-fp32.md").exists()
    assert main(["bench", "--models", "no_such_model", "-o", str(tmp_path)]) == 2
    assert "unknown model" in capsys.readouterr().err
    assert main(["bench", "--models", "aanet_tiny", "--resolutions", "huge", "-o", str(tmp_path)]) == 2
    assert "bad resolution" in capsys.readouterr().err


def test_fuse_batchnorm_keeps_the_output():
    import frsnet

    torch.manual_seed(0)
    model = frsnet.create_model("aanet_tiny")
    for m in model.modules():  # non-trivial running statistics and affine parameters
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    model.eval()
    left, right = torch.rand(1, 3, 30, 50), torch.rand(1, 3, 30, 50)
    with torch.no_grad():
        ref = model(left, right)
        n = profile.fuse_batchnorm(model)
        out = model(left, right)
    assert n > 0
    remaining = [m for m in model.modules() if type(m) is nn.BatchNorm2d]
    assert len(remaining) < n  # only BNs after deformable convs / in other positions remain
    torch.testing.assert_close(out, ref, rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="eval"):
        profile.fuse_batchnorm(model.train())


def test_backends_time_the_exported_graph_beside_torch(monkeypatch):
    """Each model on torch, onnxruntime and OpenVINO (graph exported once); a model the exporter refuses
    gets ONNX cases that are errors saying why, and its torch case still runs; ratios name the backends.
    (frsnet_aa_fast_tiny: its export takes about a third of frsnet_aa_tiny's; the deformable
    convolutions' export is exercised by test_an_isolated_case_runs_the_exported_graph.)"""
    import frsnet.deploy.onnx_export as ox

    real = ox.export_onnx

    def export(model, path, **kw):
        if "aanet" in str(path):
            raise ValueError("refused for the test")
        return real(model, path, **kw)

    monkeypatch.setattr(ox, "export_onnx", export)
    report = profile.run_benchmark(["frsnet_aa_fast_tiny", "aanet_tiny"], ["48x96"], runs=1, warmup=0,
                                   threads=1, isolate=False, log=None,
                                   backends=["torch", "onnxruntime", "openvino"])
    cases = {(c["model"], c["backend"]): c for c in report["cases"]}
    assert len(cases) == 6
    for backend in ("torch", "onnxruntime", "openvino"):
        c = cases[("frsnet_aa_fast_tiny", backend)]
        assert c["status"] == "ok" and c["latency_s"] > 0 and c["params"] > 0 and c["flops"] > 0, c
    assert cases[("aanet_tiny", "torch")]["status"] == "ok"
    for backend in ("onnxruntime", "openvino"):
        bad = cases[("aanet_tiny", backend)]
        assert bad["status"] == "error" and "refused for the test" in bad["error"]
    labels = {(r["a"], r["b"]) for r in report["ratios"]}
    assert ("frsnet_aa_fast_tiny", "aanet_tiny") in labels
    assert ("frsnet_aa_fast_tiny (onnxruntime)", "frsnet_aa_fast_tiny") in labels
    speedup = [r for r in report["ratios"] if (r["a"], r["b"]) == ("frsnet_aa_fast_tiny (openvino)", "frsnet_aa_fast_tiny")]
    assert speedup and all(r["time"] > 0 for r in speedup)
    md = bench_report.format_markdown(report)
    assert "| frsnet_aa_fast_tiny (onnxruntime) |" in md and "| aanet_tiny (openvino) |" in md


def test_an_isolated_case_runs_the_exported_graph(tmp_path):
    from frsnet.deploy.onnx_export import export_onnx
    import frsnet

    path = tmp_path / "m.onnx"
    export_onnx(frsnet.create_model("frsnet_aa_tiny").eval(), path, passes=1)  # TINY_SPEC's model, deformable convs
    spec = {**TINY_SPEC, "backend": "onnxruntime", "onnx": str(path), "runs": 1, "warmup": 0, "count_flops": False}
    rec = profile.run_case_isolated(spec)
    assert rec["status"] == "ok" and rec["backend"] == "onnxruntime" and rec["peak_mem_bytes"] > 0, rec


def test_cli_bench_backends_bad_input(tmp_path, capsys):
    assert main(["bench", "--models", "frsnet_aa_tiny", "--backends", "tensorrt", "-o", str(tmp_path)]) == 2
    assert "--backends" in capsys.readouterr().err
    assert main(["bench", "--models", "frsnet_aa_tiny", "--backends", "onnxruntime", "--precision", "bf16",
                 "-o", str(tmp_path)]) == 2
    assert "fp32 only" in capsys.readouterr().err


def test_native_bf16_case_runs_and_openvino_refuses_it():
    rec = measure_case({**TINY_SPEC, "precision": "bf16-native", "fuse_bn": True})
    assert rec["status"] == "ok", rec["error"]
    assert rec["precision"] == "bf16-native" and rec["latency_s"] > 0
    with pytest.raises(ValueError, match="bf16-native"):
        profile.check_backends(["torch", "openvino"], "bf16-native", "cpu")
