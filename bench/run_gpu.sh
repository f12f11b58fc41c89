#!/usr/bin/env bash
# GPU version of the efficiency benchmark (paper Table 3 + growth figure), in under 8 minutes.
#
# Usage: bench/run_gpu.sh OUT_DIR
#   env: MODELS (default frsnet_aa,aanet), RESOLUTIONS (default kitti,hd,4k,6k),
#        PRECISIONS (default "fp32 fp16"), DEVICE (default cuda; cpu only to try the script),
#        PYTHON (default .venv/bin/python if present, else python3), BUDGET_S (default 450).
# Writes OUT_DIR/bench-cuda-<precision>.{json,md,png} and OUT_DIR/run_gpu.log.
# Each case is a child process (CUDA OOM recorded as OOM); a case is given at most 120 s, and a
# precision is not started once BUDGET_S seconds have gone, so the whole script stays under 8 minutes.
set -euo pipefail

out="${1:?usage: bench/run_gpu.sh OUT_DIR}"
here="$(cd "$(dirname "$0")/.." && pwd)"
cd "$here"
py="${PYTHON:-}"
if [[ -z "$py" ]]; then
  if [[ -x .venv/bin/python ]]; then py=.venv/bin/python; else py=python3; fi
fi
models="${MODELS:-frsnet_aa,aanet}"
resolutions="${RESOLUTIONS:-kitti,hd,4k,6k}"
precisions="${PRECISIONS:-fp32 fp16}"
device="${DEVICE:-cuda}"
budget="${BUDGET_S:-450}"
mkdir -p "$out"
log="$out/run_gpu.log"
export PYTHONPATH="$here/src${PYTHONPATH:+:$PYTHONPATH}"

start=$SECONDS
{
  echo "# bench/run_gpu.sh $(date -Is) on $(hostname)"
  if command -v nvidia-smi >/dev/null; then nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; fi
  uptime
} | tee "$log"

for prec in $precisions; do
  if (( SECONDS - start > budget )); then
    echo "# budget of ${budget}s used: skipping precision $prec" | tee -a "$log"
    continue
  fi
  "$py" -m frsnet.cli.main bench --models "$models" --resolutions "$resolutions" --device "$device" \
    --precision "$prec" --runs 10 --warmup 3 --runs-large 3 --warmup-large 1 --timeout 120 -o "$out" \
    2>&1 | tee -a "$log"
done
echo "# done in $((SECONDS - start)) s" | tee -a "$log"
