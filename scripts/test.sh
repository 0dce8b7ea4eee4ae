#!/usr/bin/env bash
# Quick start, command 2: set up .venv and run the whole check: ruff, mypy, the import
# layers, the test suite.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/bootstrap.sh"
bash "$root/scripts/ensure_chromium.sh"
bash "$root/scripts/ensure_postgres.sh"
cd "$root"
echo "[test] ruff"
.venv/bin/ruff check .
echo "[test] mypy"
.venv/bin/mypy
echo "[test] import layers (lint-imports, contracts in pyproject.toml)"
.venv/bin/lint-imports --no-cache
echo "[test] pytest"
.venv/bin/pytest "$@"
