#!/bin/bash
# Training pairs/s of this main against an older commit, side by side (docs/training.md, session 31):
#   bash scripts/train_speed_vs_commit.sh 04a1a7e [MODELS...]
# The old commit is checked out in a temporary git worktree; this main's src/frsnet/bench/train_speed.py
# measures both trees (run on each tree's own code), fresh processes in turn, twice, one thread, 192x384,
# batch 4, bf16. Pause other trainings first (kill -STOP), or say the figures were taken under load.
set -euo pipefail
commit=${1:?usage: train_speed_vs_commit.sh COMMIT [MODELS...]}
shift || true
models=${*:-frsnet_aa_fast frsnet_aa}
source "$(dirname "$0")/worktree_lib.sh"
old_worktree "$commit"
cp "$root/src/frsnet/bench/train_speed.py" "$tmp/train_speed.py"
common=(--crop 192x384 --batch 4 --precision bf16 --threads 1 --steps 3 --warmup 1)
for m in $models; do
  for round in 1 2; do
    (cd "$tmp/old" && PYTHONPATH="$tmp/old/src" OMP_NUM_THREADS=1 "$py" "$tmp/train_speed.py" --model "$m" "${common[@]}" \
      | grep pairs/s | sed "s/^/$commit r$round: /")
    (cd "$root" && OMP_NUM_THREADS=1 "$py" -m frsnet.bench.train_speed --model "$m" "${common[@]}" --channels-last --tune-malloc \
      | grep pairs/s | sed "s/^/main r$round: /")
    (cd "$root" && OMP_NUM_THREADS=1 "$py" -m frsnet.bench.train_speed --model "$m" "${common[@]}" --channels-last --tune-malloc --freeze-bn \
      | grep pairs/s | sed "s/^/main+freeze_bn r$round: /")
  done
done
