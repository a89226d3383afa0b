#!/usr/bin/env bash
# Create (or reuse) .venv with Python 3.12 and install the project with its dev extras.
# Installing lerobot pulls torch 2.11 (a CUDA build, ~6 GB, ~3 min); it happens once per venv.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
stamp="$VENV/.installed"
if [ -f "$stamp" ] && [ "$stamp" -nt pyproject.toml ] && "$VENV/bin/python" -c 'import lerobot_policy_seq2seq' 2>/dev/null; then
  exit 0
fi
if [ ! -x "$VENV/bin/python" ]; then
  py=$(bash tools/find_python312.sh)
  echo ">> creating $VENV with $py"
  "$py" -m venv "$VENV"
fi
echo ">> installing lerobot-seq2seq and its dependencies into $VENV (first time: a few minutes)"
"$VENV/bin/python" -m pip install --quiet --upgrade pip
"$VENV/bin/python" -m pip install --quiet -e ".[dev]"
touch "$stamp"
