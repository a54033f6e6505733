#!/usr/bin/env bash
# Create (or reuse) .venv with the Python test requirements (tests/python/requirements.txt).
# Idempotent: a stamp file holds the hash of the requirements and the interpreter; when
# both match, nothing is installed and the script returns at once.
# Env: PYTHON (default python3), VENV (default .venv in the repository root).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
VENV="${VENV:-.venv}"
REQ=tests/python/requirements.txt
# MAVProxy for tests/python/test_mavproxy.py, without its declared dependencies (they
# pull opencv and vtk for the map and graph modules; the console needs pymavlink and
# pyserial, both in $REQ).
MAVPROXY="MAVProxy==1.8.75"
STAMP="$VENV/.requirements.sha256"

if ! command -v "$PYTHON" >/dev/null 2>&1; then
  echo "venv.sh: $PYTHON not found (Debian: apt-get install -y python3 python3-venv)" >&2
  exit 1
fi
want="$( { cat "$REQ"; echo "$MAVPROXY"; "$PYTHON" -c 'import sys; print(sys.version)'; } | sha256sum | cut -d' ' -f1)"
if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
  exit 0
fi
if [ ! -x "$VENV/bin/python" ]; then
  if ! "$PYTHON" -m venv --clear "$VENV"; then
    rm -rf "$VENV"
    echo "venv.sh: '$PYTHON -m venv' failed (Debian: apt-get install -y python3-venv)" >&2
    exit 1
  fi
fi
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --only-binary=:all: -r "$REQ"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps "$MAVPROXY"
echo "$want" > "$STAMP"
echo "venv.sh: $VENV ready ($("$VENV/bin/python" -c 'import pymavlink, pytest; print("pymavlink", pymavlink.__version__ if hasattr(pymavlink, "__version__") else "?", "pytest", pytest.__version__)'))"
