#!/bin/sh
# Set up (or reuse) the project's virtual environment in .venv.
#   sh bootstrap.sh          the library and its CLI
#   sh bootstrap.sh test     the same plus the test tools
# Idempotent: when .venv already holds what pyproject.toml asks for, it returns at once.
set -eu
cd "$(dirname "$0")"
extra="${1:-}"
case "$extra" in "" | test) ;; *) echo "bootstrap.sh: unknown argument '$extra' (use 'test' or nothing)" >&2; exit 2 ;; esac
PY="${PYTHON:-python3}"
stamp=".venv/.raytrace-installed${extra:+-$extra}"
want="$(cat pyproject.toml | cksum)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x .venv/bin/raytrace ]; then
    exit 0
fi
if [ ! -x .venv/bin/python ]; then
    "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
        echo "bootstrap.sh: raytrace needs Python 3.11 or newer; set PYTHON=/path/to/python3.x" >&2; exit 2; }
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".${extra:+[$extra]}"
echo "$want" > "$stamp"
