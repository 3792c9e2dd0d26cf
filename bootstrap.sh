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
for done_stamp in "$stamp" .venv/.raytrace-installed-test; do  # the test set-up covers both
    if [ -f "$done_stamp" ] && [ "$(cat "$done_stamp")" = "$want" ] && [ -x .venv/bin/raytrace ]; then
        exit 0
    fi
    [ -n "$extra" ] && break
done
if [ ! -x .venv/bin/python ]; then
    "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
        echo "bootstrap.sh: raytrace needs Python 3.11 or newer; set PYTHON=/path/to/python3.x" >&2; exit 2; }
    "$PY" -m venv .venv
fi
echo "bootstrap.sh: installing raytrace${extra:+ with its $extra tools} into .venv (log: .venv/pip.log)" >&2
if ! { .venv/bin/python -m pip install --disable-pip-version-check --upgrade pip &&
       .venv/bin/python -m pip install --disable-pip-version-check -e ".${extra:+[$extra]}"; } \
       > .venv/pip.log 2>&1; then
    cat .venv/pip.log >&2
    echo "bootstrap.sh: pip failed (log above)" >&2
    exit 1
fi
echo "$want" > "$stamp"
