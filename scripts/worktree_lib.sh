# Sourced by the side-by-side measuring scripts (train_speed_ab.sh, train_speed_vs_commit.sh,
# infer_speed_ab.sh): checks COMMIT out in a temporary git worktree at $tmp/old, removed on exit.
# Sets root (this checkout), py (its virtual environment's python) and tmp.
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
py=$root/.venv/bin/python
tmp=$(mktemp -d)
trap 'git -C "$root" worktree remove --force "$tmp/old" >/dev/null 2>&1 || true; rm -rf "$tmp"' EXIT
old_worktree() { git -C "$root" worktree add -f -q "$tmp/old" "$1"; }
