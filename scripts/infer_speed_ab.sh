#!/bin/bash
# Inference time of this tree against a commit, side by side (docs/deploy.md, session 32):
#   bash scripts/infer_speed_ab.sh COMMIT [PRECISION...]        e.g.  bash scripts/infer_speed_ab.sh 60de7fc bf16 fp32
# `frsnet bench` of each tree (its own code) on MODELS (default frsnet_aa_fast,frsnet_aa) at KITTI size,
# THREADS (default 2) threads, BatchNorm folded, 5 timed runs; fresh processes in turn, ROUNDS (default 2)
# times. Pause other work first (kill -STOP), or say the figures were taken under load.
set -euo pipefail
commit=${1:?usage: infer_speed_ab.sh COMMIT [PRECISION...]}
shift || true
precisions=${*:-bf16}
models=${MODELS:-frsnet_aa_fast,frsnet_aa}
threads=${THREADS:-2}
rounds=${ROUNDS:-2}
source "$(dirname "$0")/worktree_lib.sh"
old_worktree "$commit"
for p in $precisions; do
  for round in $(seq "$rounds"); do
    for tree in old this; do
      src=$root/src; [ "$tree" = old ] && src=$tmp/old/src
      out=$tmp/$tree-$p-$round
      PYTHONPATH=$src OMP_NUM_THREADS=$threads "$py" -m frsnet.cli.main bench --models "$models" --resolutions kitti \
        --precision "$p" --threads "$threads" --fuse-bn --runs 5 --warmup 1 -o "$out" >/dev/null
      "$py" - "$out/bench-cpu-$p.json" "$([ "$tree" = old ] && echo "$commit" || echo this) r$round $p" <<'PY'
import json, sys
for r in json.load(open(sys.argv[1]))["cases"]:
    print(sys.argv[2], r["model"], r["resolution"], f"{r['latency_s']:.3f} s" if r["status"] == "ok" else r["status"],
          f"peak {r['peak_mem_bytes'] / 2**30:.2f} GiB" if r.get("peak_mem_bytes") else "")
PY
    done
  done
done
