#!/usr/bin/env bash
# Create (or update) the project's virtual environment at .venv in the repository root.
# Idempotent: the install step is skipped when pyproject.toml has not changed since the last one.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

py=""
for candidate in python3.11 python3; do
  if command -v "$candidate" >/dev/null 2>&1 \
     && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
    py=$(command -v "$candidate"); break
  fi
done
if [ -z "$py" ]; then
  echo "MyoReach needs Python 3.11 (python3.11 on PATH)." >&2
  exit 1
fi

if [ ! -x .venv/bin/python ]; then
  echo "[bootstrap] creating .venv with $py"
  "$py" -m venv .venv
fi

stamp=.venv/.myoreach-install-stamp
want=$(cat pyproject.toml scripts/bootstrap.sh | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[bootstrap] installing dependencies into .venv (first run takes a few minutes)"
  .venv/bin/python -m pip install --quiet --upgrade pip setuptools wheel
  # torch first and by exact pin: the CPU build of 2.13.0 is what the machines provide.
  .venv/bin/python -m pip install --quiet "torch==2.13.0"
  .venv/bin/python -m pip install --quiet -e ".[dev]"
  echo "$want" > "$stamp"
fi
