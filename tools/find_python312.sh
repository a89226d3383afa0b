#!/usr/bin/env bash
# Print a command that runs Python 3.12 (lerobot 0.6 needs >= 3.12), or fail with a hint.
# Order: $PYTHON312, a working `python3.12`, pyenv's 3.12.x (PYENV_VERSION=... python3.12 or its binary).
set -u
try() { "$@" -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; }
if [ -n "${PYTHON312:-}" ] && try $PYTHON312; then echo "$PYTHON312"; exit 0; fi
if command -v python3.12 >/dev/null 2>&1 && try python3.12; then command -v python3.12; exit 0; fi
if command -v pyenv >/dev/null 2>&1; then
  root=$(pyenv root)
  for v in $(ls "$root/versions" 2>/dev/null | grep -E '^3\.12(\.[0-9]+)?$' | sort -t. -k3 -n -r); do
    if try "$root/versions/$v/bin/python3.12"; then echo "$root/versions/$v/bin/python3.12"; exit 0; fi
  done
fi
echo "error: Python 3.12 not found (lerobot 0.6 needs it). Install it (e.g. 'pyenv install 3.12') or set PYTHON312=/path/to/python3.12." >&2
exit 1
