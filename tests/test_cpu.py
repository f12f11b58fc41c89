"""frsnet.cpu: the bf16 probe and the warning for a bf16 precision that this CPU would only emulate."""
import warnings

import pytest
import torch

import frsnet.cpu as C
from frsnet.api import as_precision


def test_probe_is_a_bool_and_agrees_with_the_isa_probes():
    has = C.cpu_has_bf16()
    assert isinstance(has, bool)
    assert has == bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


@pytest.mark.parametrize("has_bf16", [False, True])
def test_warns_only_for_emulated_bf16_on_the_cpu(monkeypatch, has_bf16):
    monkeypatch.setattr(C, "cpu_has_bf16", lambda: has_bf16)
    for precision, device in [("bf16", "cpu"), ("bf16-native", "cpu"), ("fp32", "cpu"), ("fp16", "cpu"),
                              ("bf16", "meta")]:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            said = C.warn_if_emulated(precision, device)
        expected = not has_bf16 and precision.startswith("bf16") and device == "cpu"
        assert said == expected
        assert [w.category for w in seen] == ([C.SlowPrecisionWarning] if expected else [])
        if expected:
            assert "fp32" in str(seen[0].message) and precision in str(seen[0].message)


def test_as_precision_warns_for_a_cpu_model_without_bf16(monkeypatch):
    monkeypatch.setattr(C, "cpu_has_bf16", lambda: False)
    with pytest.warns(C.SlowPrecisionWarning, match="no bf16 arithmetic"):
        as_precision(torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3)).eval(), "bf16")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        as_precision(torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3)).eval(), "fp32")  # fp32 says nothing
    monkeypatch.setattr(C, "cpu_has_bf16", lambda: True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        as_precision(torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3)).eval(), "bf16-native")


def test_cli_shows_the_warning_as_one_line(capsys):
    from frsnet.cli.main import _one_line_warnings

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        with _one_line_warnings():
            warnings.warn("emulated here", C.SlowPrecisionWarning)
    err = capsys.readouterr().err
    assert err == "frsnet: warning: emulated here\n"
