# Sourced by the scripts/*.sh device scripts: cd to the repository root, pick the Python
# ($PYTHON, else the project's .venv, else python3) as $py, and put src/ on PYTHONPATH.
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-}"
if [[ -z "$py" ]]; then
  if [[ -x .venv/bin/python ]]; then py=.venv/bin/python; else py=python3; fi
fi
export PYTHONPATH="$here/src${PYTHONPATH:+:$PYTHONPATH}"
