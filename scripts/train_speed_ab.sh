#!/bin/bash
# Training pairs/s of this tree against a commit, with the same switches on both (docs/training.md,
# session 32, "Layouts that match"):
#   bash scripts/train_speed_ab.sh COMMIT [PRECISION...]      e.g.  bash scripts/train_speed_ab.sh 60de7fc fp32 bf16
# MODELS (default "frsnet_aa_fast frsnet_aa") and FLAGS (default: the campaign's switches) from the
# environment (NEW_FLAGS: switches only this tree has). The commit is checked out in a
# temporary git worktree; this tree's
# src/frsnet/bench/train_speed.py measures both (each on its own code), fresh processes in turn, ROUNDS
# times (default 2), one thread, 192x384, batch 4. Pause other trainings first (kill -STOP), or say the
# figures were taken under load.
set -euo pipefail
commit=${1:?usage: train_speed_ab.sh COMMIT [PRECISION...]}
shift || true
precisions=${*:-bf16}
models=${MODELS:-frsnet_aa_fast frsnet_aa}
flags=${FLAGS:---channels-last --tune-malloc --freeze-bn}
new_flags=${NEW_FLAGS:-}   # switches only this tree has, added to its runs only
rounds=${ROUNDS:-2}
source "$(dirname "$0")/worktree_lib.sh"
old_worktree "$commit"
cp "$root/src/frsnet/bench/train_speed.py" "$tmp/train_speed.py"
for m in $models; do
  for p in $precisions; do
    common=(--model "$m" --crop 192x384 --batch 4 --precision "$p" --threads 1 --steps 3 --warmup 1 $flags)
    for round in $(seq "$rounds"); do
      (cd "$tmp/old" && PYTHONPATH="$tmp/old/src" OMP_NUM_THREADS=1 "$py" "$tmp/train_speed.py" "${common[@]}" \
        | grep pairs/s | sed "s/^/$commit r$round: /")
      (cd "$root" && PYTHONPATH="$root/src" OMP_NUM_THREADS=1 "$py" -m frsnet.bench.train_speed "${common[@]}" $new_flags \
        | grep pairs/s | sed "s/^/this r$round: /")
    done
  done
done
