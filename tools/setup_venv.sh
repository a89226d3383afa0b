#!/usr/bin/env bash
# Create (or reuse) .venv with Python 3.12 and install the project with its dev extras.
# Installing lerobot pulls torch 2.11 (a CUDA build, ~6 GB, ~3 min); it happens once per venv.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
stamp="$VENV/.installed"
# The install also compiles the optional C extensions sim_envs._impedance (the fast impedance controller)
# and lerobot_seq2seq._planner (the batch-1 planner) in place (setup.py). Reinstall when the build files
# or a C source changed, or when the stamp says the extensions were built but one is gone (git clean); a
# build that failed (no compiler) is not retried until one of those files changes.
native_modules='import sim_envs._impedance, lerobot_seq2seq._planner'
up_to_date() {
  [ -f "$stamp" ] || return 1
  for f in pyproject.toml setup.py sim_envs/_impedance.c lerobot_seq2seq/_planner.c; do
    [ "$stamp" -nt "$f" ] || return 1
  done
  "$VENV/bin/python" -c 'import lerobot_policy_seq2seq' 2>/dev/null || return 1
  if grep -qx 'native=1' "$stamp" && ! "$VENV/bin/python" -c "$native_modules" 2>/dev/null; then
    return 1
  fi
}
if up_to_date; then
  exit 0
fi
if [ ! -x "$VENV/bin/python" ]; then
  py=$(bash tools/find_python312.sh)
  echo ">> creating $VENV with $py"
  "$py" -m venv "$VENV"
fi
echo ">> installing lerobot-seq2seq and its dependencies into $VENV (first time: a few minutes)"
"$VENV/bin/python" -m pip install --quiet --upgrade pip
# franka-sim: franky-control + franky-sim for tests/franka (the Franka plugin; pure wheels, no torch change);
# cluster, rl, bags, hdf5: the optional dependencies the tests exercise (dataset_tools/optional.py)
"$VENV/bin/python" -m pip install --quiet -e ".[dev,franka-sim,cluster,rl,bags,hdf5]"
if "$VENV/bin/python" -c "$native_modules" 2>/dev/null; then
  echo native=1 >"$stamp"
else
  echo ">> note: the compiled impedance controller and planner (sim_envs/_impedance.c," \
    "lerobot_seq2seq/_planner.c) were not built (no C compiler or Python headers?): the envs and the" \
    "planner run their slower Python/PyTorch versions. Install gcc, then touch setup.py and rerun." >&2
  echo native=0 >"$stamp"
fi
