"""What a training run writes besides its checkpoints: logs, the resolved config and the weight exports.

* :class:`CSVLog` — one append-only CSV file; on resume, rows past the resumed step are dropped.
* :class:`RunLogs` — a run's ``train.csv``, ``val.csv``, ``val_real.csv`` and TensorBoard events.
* :class:`WeightExporter` — ``<model>.safetensors`` (+ ``_step<N>`` snapshots, ``_ema`` files,
  ``best.safetensors``) with the run's metadata record.
* :func:`write_config` — ``config.yaml``, the resolved config.

Only rank 0 builds these (:func:`frsnet.train.trainer.train`).
"""
from __future__ import annotations

import contextlib
import csv
import json
import sys
from pathlib import Path

import torch

from .data import describe_data
from .validation import RealValidation

TRAIN_FIELDS = ["step", "epoch", "loss", "epe", "lr", "grad_norm", "samples_per_s", "skipped"]
VAL_FIELDS = ["step", "epe", "bad1", "bad3", "n_pairs"]
VAL_REAL_FIELDS = ["step", "group", "epe", "bad2", "bad3", "d1", "pixels", "pairs", "time_s"]


class CSVLog:
    """Append-only CSV log; on resume, rows past the resumed step are dropped (they were redone)."""

    def __init__(self, path: Path, fields: list[str], resume_step: int | None):
        self.path, self.fields = path, fields
        if resume_step is not None and path.is_file():
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if r.get("step") and int(r["step"]) <= resume_step]
            self._write_all(rows)
        elif not path.is_file() or resume_step is None:
            self._write_all([])

    def _write_all(self, rows):
        with open(self.path, "w", newline="") as f:
            w = csv.DictWriter(f, self.fields, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)

    def write(self, row: dict) -> None:
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.fields, extrasaction="ignore").writerow(row)


class RunLogs:
    """A run's CSV logs (``log.csv``) and TensorBoard events (``log.tensorboard``, if installed)."""

    def __init__(self, cfg: dict, out: Path, resumed_at: int | None, with_real: bool):
        self.csv: dict[str, CSVLog] = {}
        self.writer = None
        if cfg["log"]["csv"]:
            self.csv["train"] = CSVLog(out / "train.csv", TRAIN_FIELDS, resumed_at)
            self.csv["val"] = CSVLog(out / "val.csv", VAL_FIELDS, resumed_at)
            if with_real:
                self.csv["val_real"] = CSVLog(out / "val_real.csv", VAL_REAL_FIELDS, resumed_at)
        if cfg["log"]["tensorboard"]:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.writer = SummaryWriter(str(out / "tb"), purge_step=resumed_at)
            except ModuleNotFoundError:
                print("frsnet train: TensorBoard logging needs tensorboard: pip install tensorboard (CSV only)",
                      file=sys.stderr)

    def train(self, row: dict) -> None:
        """One ``train.csv`` row (``TRAIN_FIELDS``)."""
        if "train" in self.csv:
            self.csv["train"].write(row)
        if self.writer is not None:
            for k in ("loss", "epe", "lr", "samples_per_s"):
                self.writer.add_scalar(f"train/{k}", row[k], row["step"])

    def val(self, step: int, metrics: dict) -> None:
        """The synthetic validation's pooled metrics at ``step``."""
        if "val" in self.csv:
            self.csv["val"].write({"step": step, **metrics})
        if self.writer is not None:
            for k in ("epe", "bad1", "bad3"):
                self.writer.add_scalar(f"val/{k}", metrics[k], step)

    def val_real(self, step: int, real: dict) -> None:
        """The real pairs' metrics (``RealValidation.run``) at ``step``: one row per group and ``(all)``."""
        if "val_real" in self.csv:
            for row in RealValidation.rows(step, real):
                self.csv["val_real"].write(row)
        if self.writer is not None:
            for g, m in [*real["groups"].items(), ("all", real["all"])]:
                tag = "".join(c if c.isalnum() else "_" for c in g)
                for k in ("epe", "bad3", "d1"):
                    self.writer.add_scalar(f"val_real/{tag}/{k}", m[k], step)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


class WeightExporter:
    """Writes the trained weights with the run's metadata record (rank 0).

    ``state`` is the trainer's live state dict (its ``step`` names the snapshots); ``ema`` the weight
    EMA or ``None``; ``val_data`` the synthetic validation section (``None``: no validation);
    ``real_val`` the real-pair validation or ``None``; ``recal_batches`` and ``recal_batch_size``
    describe a BatchNorm-recalibrated copy's batches (recorded when a copy is exported).
    """

    def __init__(self, cfg: dict, out: Path, model: torch.nn.Module, state: dict, save_weights, *, ema=None,
                 val_data: dict | None = None, real_val=None, world_size: int = 1, recal_batches: int = 0,
                 recal_batch_size: int = 0):
        self.cfg, self.out, self.model, self.state, self.save_weights = cfg, out, model, state, save_weights
        self.ema, self.val_data, self.real_val, self.world_size = ema, val_data, real_val, world_size
        self.recal_batches, self.recal_batch_size = recal_batches, recal_batch_size
        self.name = Path(cfg["export"]["name"] or f"{cfg['model']['name']}.safetensors")
        self.dtype = {"float16": torch.float16, "bfloat16": torch.bfloat16, "float32": None}[cfg["export"]["dtype"]]

    @property
    def path(self) -> Path:
        """The latest export: ``out_dir/<model>.safetensors`` (or ``export.name``)."""
        return self.out / self.name

    def export(self, path: Path, metrics: dict | None, real: dict | None = None, averaged: bool = False,
               net: torch.nn.Module | None = None) -> None:
        """Write the trained weights (``net``: a recalibrated copy of them), or with ``averaged`` the
        EMA's, with the run's metadata.

        The EMA is not validated (that would double the cost of every validation): its file carries
        no metrics, and is scored afterwards like any snapshot (scripts/devval_score.py).
        """
        cfg, model, ema = self.cfg, self.model, self.ema
        net = model if net is None or averaged else net
        meta = {"recipe": cfg, "steps": self.state["step"], "data": describe_data(cfg["data"]),
                "val_data": describe_data(self.val_data) if self.val_data is not None else None,
                "metrics": {"val": metrics} if metrics and not averaged else {}, "trained_by": "frsnet train",
                "world_size": self.world_size}
        if self.real_val is not None:
            meta["val_real_data"] = self.real_val.describe()
            if real and not averaged:
                meta["metrics"]["val_real"] = real
        if ema is not None:
            meta["ema"] = {"decay": ema.decay, "updates": ema.updates, "averaged": averaged}
        if net is not model:
            meta["bn_recalibrated"] = {"batches": self.recal_batches, "batch_size": self.recal_batch_size}
        with ema.applied(model) if averaged else contextlib.nullcontext():
            self.save_weights(net, path, metadata=meta, dtype=self.dtype)

    def export_all(self, metrics: dict | None, real: dict | None, net: torch.nn.Module | None = None) -> None:
        """The latest weights (and snapshots, if configured); the same again for the EMA."""
        name = self.name
        for averaged, tag in ((False, ""), (True, "_ema")) if self.ema is not None else ((False, ""),):
            self.export(self.out / f"{name.stem}{tag}{name.suffix}", metrics, real, averaged, net)
            if self.cfg["export"].get("snapshots"):  # one file per validation, to score later on real pairs
                self.export(self.out / f"{name.stem}{tag}_step{self.state['step']:07d}{name.suffix}", metrics,
                            real, averaged, net)


def write_config(path: Path, cfg: dict) -> None:
    """``config.yaml``: the resolved config (JSON if PyYAML is missing), written atomically."""
    from frsnet.io.atomic import atomic_write_bytes

    try:
        import yaml

        text = yaml.safe_dump(cfg, sort_keys=False)
    except ModuleNotFoundError:  # pragma: no cover
        text = json.dumps(cfg, indent=2)
    atomic_write_bytes(path, text.encode())
