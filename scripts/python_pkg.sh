#!/usr/bin/env bash
# Build and install the `qball` Python package (python/: PyO3 + maturin, an abi3 wheel)
# into .venv (made by scripts/venv.sh first). Idempotent: a stamp holds the hash of the
# sources it was built from; when they match, nothing is rebuilt.
# Env: VENV (default .venv in the repository root).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${VENV:-.venv}"
scripts/venv.sh
STAMP="$VENV/.qball-package.sha256"
want="$(find python/src python/qball python/Cargo.toml python/pyproject.toml autopilot/src autopilot/Cargo.toml \
  mission/src mission/missions mission/Cargo.toml sitl/src sitl/Cargo.toml qball/src qball/Cargo.toml \
  -type f -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] && "$VENV/bin/python" -c 'import qball' 2>/dev/null; then
  exit 0
fi
"$VENV/bin/python" -m pip install -q --disable-pip-version-check ./python
echo "$want" > "$STAMP"
echo "python_pkg.sh: qball installed into $VENV ($("$VENV/bin/python" -c 'import qball; print(len(qball.missions()), "missions")'))"
