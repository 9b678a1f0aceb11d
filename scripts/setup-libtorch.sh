#!/usr/bin/env bash
# Makes libtorch available to the `derl-runtime` crate (tch 0.26 needs PyTorch 2.13.0).
#
# Creates the project-local virtualenv `.venv` with `torch==2.13.0` from PyPI when it
# is absent (idempotent: a venv whose torch imports at the right version is reused),
# then prints the environment exports the build needs on stdout:
#
#     eval "$(scripts/setup-libtorch.sh)"
#     cargo build -p derl-runtime
#
# Progress and errors go to stderr, so `eval` only ever sees the exports.
# Override the interpreter with PYTHON=/path/to/python3 (3.10 or newer).
set -euo pipefail

TORCH_VERSION="2.13.0"
# The installer the venv uses (scripts/pip-install.sh uses it too).
UV_VERSION="0.13.15"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${DERL_VENV:-$ROOT/.venv}"
PY="$VENV/bin/python"

have_torch() {
    [ -x "$PY" ] && "$PY" - "$TORCH_VERSION" 2>/dev/null <<'PYEOF'
import sys, torch
sys.exit(0 if torch.__version__.split("+")[0] == sys.argv[1] else 1)
PYEOF
}

if ! have_torch; then
    echo "setup-libtorch: installing torch==$TORCH_VERSION into $VENV (one time, several GB)" >&2
    if [ ! -x "$PY" ]; then
        "${PYTHON:-python3}" -m venv "$VENV" >&2 || {
            echo "setup-libtorch: could not create a virtualenv with ${PYTHON:-python3};" \
                 "install python3-venv (Debian/Ubuntu: apt-get install python3-venv) or set PYTHON" >&2
            exit 1
        }
    fi
    # uv (a PyPI package) downloads torch's ~3 GB of wheels in parallel: about a
    # minute where pip takes five or more. pip installs it when uv cannot be had.
    "$PY" -m pip install --quiet --disable-pip-version-check "uv==$UV_VERSION" >&2 \
        || echo "setup-libtorch: could not install uv; installing torch with pip (slower)" >&2
    if [ -x "$VENV/bin/uv" ]; then
        "$VENV/bin/uv" pip install --quiet --python "$PY" "torch==$TORCH_VERSION" >&2
    else
        "$PY" -m pip install --quiet --disable-pip-version-check "torch==$TORCH_VERSION" >&2
    fi || {
        echo "setup-libtorch: could not install torch==$TORCH_VERSION from PyPI;" \
             "check network access to pypi.org and free disk space (about 6 GB)" >&2
        exit 1
    }
    have_torch || { echo "setup-libtorch: torch installed but does not import" >&2; exit 1; }
    echo "[libtorch] ${SECONDS} s wall (venv, uv and torch==$TORCH_VERSION)" >&2
fi

# torch-sys asks this python for the libtorch paths and checks the version.
echo "export LIBTORCH_USE_PYTORCH=1"
echo "export VIRTUAL_ENV='$VENV'"
echo "export PATH='$VENV/bin':\"\$PATH\""
