#!/usr/bin/env bash
# A short training burst on a lent CUDA GPU (issue 13): the campaign recipe, warm-started from the
# bundled weights (or INIT), stopped by the trainer itself before the lease ends, weights brought back.
#
# Usage: scripts/gpu_train_burst.sh OUT_DIR
#   env: INIT (default: default = the bundled weights), MODEL (frsnet_aa_fast), SECONDS_BUDGET (480:
#        train.max_seconds, the trainer checkpoints, validates and exports at that point), BATCH (32),
#        WORKERS (12 synthetic-data processes), PRECISION (bf16), DEVICE (cuda; cpu only to try the
#        script), STEPS (100000: the budget, not the steps, ends the run), EXTRA (more key=value overrides)
# Writes OUT_DIR/run/{MODEL.safetensors, MODEL_step*.safetensors, train.csv, val.csv, config.yaml} and
# OUT_DIR/burst.log; the optimiser checkpoint (checkpoints/*.pt) is deleted at the end: never commit it.
# Score the snapshots here afterwards: scripts/devval_score.py --weights step=OUT_DIR/run/MODEL_stepN.safetensors
set -euo pipefail

out="${1:?usage: scripts/gpu_train_burst.sh OUT_DIR}"
source "$(dirname "$0")/repo_env.sh"
mkdir -p "$out"
log="$out/burst.log"
model="${MODEL:-frsnet_aa_fast}"
budget="${SECONDS_BUDGET:-480}"
# hard cap a little above the trainer's own budget: the final validation and export must fit
hard=$((budget + 90))
{
  echo "# gpu_train_burst: $(date -u +%FT%TZ) model=$model budget=${budget}s device=${DEVICE:-cuda}"
  "$py" -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available(), torch.cuda.get_device_name(0) if torch.cuda.is_available() else '')"
} | tee "$log"
# shellcheck disable=SC2086
timeout --signal=TERM "$hard" "$py" -m frsnet.cli.main train --config configs/campaign_frsnet_aa_fast.yaml \
  model.name="$model" init_weights="${INIT:-default}" out_dir="$out/run" resume=false \
  train.device="${DEVICE:-cuda}" train.precision="${PRECISION:-bf16}" train.batch_size="${BATCH:-32}" \
  train.num_workers="${WORKERS:-12}" train.num_threads=4 train.steps="${STEPS:-100000}" "train.milestones=[]" \
  train.max_seconds="$budget" train.checkpoint_every=200 val.every=200 log.progress=false ${EXTRA:-} \
  2>&1 | tee -a "$log"
rc=${PIPESTATUS[0]}
rm -rf "$out/run/checkpoints"
echo "# exit $rc; weights:" | tee -a "$log"
ls -l "$out/run"/*.safetensors 2>/dev/null | tee -a "$log" || true
exit "$rc"
