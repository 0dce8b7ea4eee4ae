#!/usr/bin/env bash
# The storage tests run the migrations on a real, throw-away PostgreSQL server (started by the
# tests themselves on 127.0.0.1). Install Debian's server binaries when they are missing.
set -euo pipefail
if compgen -G "/usr/lib/postgresql/*/bin/initdb" >/dev/null; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "[postgres] PostgreSQL's server binaries are missing and apt-get is not available:" \
       "install PostgreSQL so that the storage tests can run." >&2
  exit 1
fi
sudo_cmd=""
if [ "$(id -u)" != "0" ]; then sudo_cmd="sudo"; fi
echo "[postgres] installing Debian's postgresql"
$sudo_cmd apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq postgresql >/dev/null
