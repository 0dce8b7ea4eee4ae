#!/usr/bin/env bash
# Quick start, command 1: set up .venv and start the main job (`myoreach up`).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/bootstrap.sh"
cd "$root"
exec .venv/bin/myoreach up "$@"
