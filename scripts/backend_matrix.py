"""Backend x precision x model x size: the table of docs/benchmarks.md ("Backends and precisions").

    OMP_NUM_THREADS=1 python scripts/backend_matrix.py --threads 1 -o scripts/results/session33/matrix
    python scripts/backend_matrix.py --table-only -o scripts/results/session33/matrix   # re-print the table

Runs ``frsnet bench`` three times — fp32 on torch, onnxruntime and OpenVINO; bf16 on torch (autocast) and
OpenVINO; bf16-native on torch — over MODELS and SIZES (BatchNorm folded, every case in its own process,
median of --runs, one timed run from 4 MP up), then prints one Markdown table: a row per model and size,
a column per backend and precision, seconds and peak memory, with the ratio to torch fp32 of that row.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

RUNS = (("fp32", "torch,onnxruntime,openvino"), ("bf16", "torch,openvino"), ("bf16-native", "torch"))
COLUMNS = (("torch", "fp32"), ("onnxruntime", "fp32"), ("openvino", "fp32"), ("torch", "bf16"),
           ("openvino", "bf16"), ("torch", "bf16-native"))


def run(out: Path, models: str, sizes: str, threads: int, runs: int, timeout: int) -> None:
    for precision, backends in RUNS:
        cmd = [sys.executable, "-m", "frsnet.cli.main", "bench", "--models", models, "--resolutions", sizes,
               "--backends", backends, "--precision", precision, "--runs", str(runs), "--warmup", "1",
               "--runs-large", "1", "--threads", str(threads), "--fuse-bn", "--timeout", str(timeout),
               "-o", str(out / precision)]
        print("+", " ".join(cmd[1:]), flush=True)
        subprocess.run(cmd, check=True, env={**os.environ, "OMP_NUM_THREADS": str(threads)})


def table(out: Path) -> str:
    cells, order, meta = {}, [], []
    for precision, _ in RUNS:
        path = out / precision / f"bench-cpu-{precision}.json"
        if not path.is_file():
            continue
        data = json.loads(path.read_text())
        m = data["meta"]
        meta.append(f"{precision}: started {m.get('started', '?')}, load {m.get('load_before', '?')}")
        for c in data["cases"]:
            key = (c["model"], c["resolution"])
            if key not in order:
                order.append(key)
            cells[key + (c.get("backend") or "torch", c["precision"])] = c
    head = "| model | size | " + " | ".join(f"{b} {p}" for b, p in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (2 + len(COLUMNS))]
    for model, res in order:
        base = cells.get((model, res, "torch", "fp32"))
        row = []
        for b, p in COLUMNS:
            c = cells.get((model, res, b, p))
            if c is None:
                row.append("")
            elif c["status"] != "ok":
                row.append(c["status"])
            else:
                s = f"{c['latency_s']:.3f} s"
                if base and base["status"] == "ok" and (b, p) != ("torch", "fp32"):
                    s += f" ({c['latency_s'] / base['latency_s']:.2f}×)"
                if c.get("peak_mem_bytes"):
                    s += f", {c['peak_mem_bytes'] / 2**30:.2f} GiB"
                row.append(s)
        lines.append(f"| `{model}` | {res} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n\n" + "; ".join(meta) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--models", default="frsnet_aa_fast,frsnet_aa,aanet")
    ap.add_argument("--sizes", default="kitti,hd,4k")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--timeout", type=int, default=1200, help="seconds per case")
    ap.add_argument("--table-only", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if not args.table_only:
        run(out, args.models, args.sizes, args.threads, args.runs, args.timeout)
    text = table(out)
    (out / "matrix.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
