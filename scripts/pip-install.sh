#!/usr/bin/env bash
# Installs pip arguments into the project venv: with the venv's uv when it has
# one (parallel downloads; scripts/setup-libtorch.sh installs it), else pip.
#
#     scripts/pip-install.sh -r requirements.txt
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${DERL_VENV:-$ROOT/.venv}"
if [ -x "$VENV/bin/uv" ]; then
    exec "$VENV/bin/uv" pip install --quiet --python "$VENV/bin/python" "$@"
fi
exec "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "$@"
