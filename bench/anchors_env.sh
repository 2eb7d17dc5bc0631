#!/usr/bin/env bash
# Make the anchors' venv (actipy, wristpy, scikit-digital-health) on first use.
#
# The package never depends on these tools: the gravity bench calls them in a subprocess
# with this venv's python. Usage: bench/anchors_env.sh [VENV_DIR]; prints the python path.
set -euo pipefail
VENV="${1:-${ACCEL_SELFCAL_ANCHORS_VENV:-/tmp/accel_selfcal_anchors_venv}}"
PY="$VENV/bin/python"
if [ ! -x "$PY" ] || ! "$PY" -c 'import actipy, wristpy, skdh' 2>/dev/null; then
    echo "anchors_env: creating $VENV (a few minutes)" >&2
    python3 -m venv "$VENV"
    "$PY" -m pip install --quiet --upgrade pip >&2
    "$PY" -m pip install --quiet actipy==3.8.3 wristpy==0.2.10 \
        scikit-digital-health==0.17.18 >&2
fi
echo "$PY"
