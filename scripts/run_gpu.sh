#!/usr/bin/env bash
# GPU version of the efficiency benchmark (paper Table 3 + growth figure), in under 8 minutes.
#
# Usage: scripts/run_gpu.sh OUT_DIR
#   env: MODELS (default frsnet_aa,aanet), RESOLUTIONS (default kitti,hd,4k,6k),
#        PRECISIONS (default "fp32 fp16"), DEVICE (default cuda; cpu only to try the script),
#        PYTHON (default .venv/bin/python if present, else python3), BUDGET_S (default 300),
#        TOTAL_S (default 470: hard wall-clock cap of the whole script).
# Writes OUT_DIR/bench-cuda-<precision>.{json,md,png} and OUT_DIR/run_gpu.log.
# Each case is a child process (CUDA OOM recorded as OOM); a case is given at most 90 s, a precision
# is not started once BUDGET_S seconds have gone, and a precision still running at TOTAL_S is killed
# (its log stays, its JSON/PNG are not written), so the whole script stays under 8 minutes.
set -euo pipefail

out="${1:?usage: scripts/run_gpu.sh OUT_DIR}"
source "$(dirname "$0")/repo_env.sh"
models="${MODELS:-frsnet_aa,aanet}"
resolutions="${RESOLUTIONS:-kitti,hd,4k,6k}"
precisions="${PRECISIONS:-fp32 fp16}"
device="${DEVICE:-cuda}"
budget="${BUDGET_S:-300}"
total="${TOTAL_S:-470}"
mkdir -p "$out"
log="$out/run_gpu.log"

start=$SECONDS
{
  echo "# scripts/run_gpu.sh $(date -Is) on $(hostname)"
  if command -v nvidia-smi >/dev/null; then nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; fi
  uptime
} | tee "$log"

for prec in $precisions; do
  if (( SECONDS - start > budget )); then
    echo "# budget of ${budget}s used: skipping precision $prec" | tee -a "$log"
    continue
  fi
  left=$(( total - (SECONDS - start) ))
  timeout --signal=TERM --kill-after=10 "$left" "$py" -m frsnet.cli.main bench --models "$models" --resolutions "$resolutions" --device "$device" \
    --precision "$prec" --runs 10 --warmup 3 --runs-large 3 --warmup-large 1 --timeout 90 -o "$out" \
    2>&1 | tee -a "$log" || echo "# precision $prec stopped (time cap or error)" | tee -a "$log"
done
echo "# done in $((SECONDS - start)) s" | tee -a "$log"
