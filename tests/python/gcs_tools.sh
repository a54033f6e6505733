#!/usr/bin/env bash
# Create (or reuse) .venv-gcs with MAVSDK-Python (check_mavsdk.py) and MAVProxy (console
# only, --no-deps; to try by hand: CI's test_mavproxy.py uses the one in .venv). Apart
# from .venv (scripts/venv.sh) so the test venv stays small.
# Idempotent: a stamp file holds the hash of what was installed and the interpreter.
set -euo pipefail
cd "$(dirname "$0")/../.."
PYTHON="${PYTHON:-python3}"
VENV="${VENV_GCS:-.venv-gcs}"
REQ=tests/python/requirements-gcs.txt
MAVPROXY="MAVProxy==1.8.75"
STAMP="$VENV/.requirements.sha256"

want="$( { cat "$REQ"; echo "$MAVPROXY"; "$PYTHON" -c 'import sys; print(sys.version)'; } | sha256sum | cut -d' ' -f1)"
if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
  exit 0
fi
if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv --clear "$VENV" || {
    rm -rf "$VENV"
    echo "gcs_tools.sh: '$PYTHON -m venv' failed (Debian: apt-get install -y python3-venv)" >&2
    exit 1
  }
fi
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --only-binary=:all: -r "$REQ"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps "$MAVPROXY"
echo "$want" > "$STAMP"
"$VENV/bin/python" - <<'PY'
import importlib.metadata as m
print("gcs_tools.sh: .venv-gcs ready:", ", ".join(f"{p} {m.version(p)}" for p in ("mavsdk", "MAVProxy", "pymavlink")))
PY
