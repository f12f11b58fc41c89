"""frsnet.bench.train_speed: one measured training step per switch, on a tiny model."""
import pytest

from frsnet.bench import train_speed


@pytest.mark.parametrize("channels_last, freeze_bn", [(False, False), (True, False), (True, True)])
def test_measure_reports_pairs_per_second_and_phases(channels_last, freeze_bn):
    r = train_speed.measure("frsnet_aa_fast_tiny", (48, 96), batch=2, precision="fp32", steps=1, warmup=0,
                            channels_last=channels_last, threads=1, freeze_bn=freeze_bn)
    assert r["channels_last"] is channels_last and r["freeze_bn"] is freeze_bn
    assert r["pairs_per_s"] > 0
    assert set(r["phase_s"]) == {"forward", "loss", "backward", "optimizer", "total"}
    assert r["phase_s"]["total"] >= r["phase_s"]["forward"]


def test_profile_table_and_cli(tmp_path, capsys):
    out = tmp_path / "r.json"
    train_speed.main(["--model", "frsnet_aa_fast_tiny", "--crop", "48x96", "--batch", "2", "--steps", "1",
                      "--warmup", "0", "--threads", "1", "--profile", "--json", str(out)])
    text = capsys.readouterr().out
    assert "pairs/s" in text and "convolution" in text  # the profiler table names the conv ops
    assert out.is_file()
