#!/usr/bin/env bash
# Set up somgen on a fresh Debian/Ubuntu machine: the system libraries open3d links against
# (installed with apt-get only when missing), then a virtual environment in .venv with somgen and its
# test tools. Safe to re-run: it skips whatever is already in place. `--check` only lists missing libraries.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
VENV=${VENV:-.venv}
# The extras to install: none for the demo; `make test` passes every extra the suite exercises
# (test,ifc,learn,dask,gpu; habitat-lab is installed by its own test, see docs/datasets.md).
EXTRAS=${EXTRAS:-}

missing=()
# Read the linker cache once: 'ldconfig -p | grep -q' would die of SIGPIPE under pipefail.
libs=$( (ldconfig -p || /sbin/ldconfig -p) 2>/dev/null || true)
have_lib() { [[ "$libs" == *"$1"* ]]; }
have_lib 'libusb-1.0.so.0' || missing+=(libusb-1.0-0)
have_lib 'libgomp.so.1'    || missing+=(libgomp1)
have_lib 'libGL.so.1'      || missing+=(libgl1)
have_lib 'libEGL.so.1'     || missing+=(libegl1)
# the browser test of `somgen browse` drives Debian's chromium (Playwright's own browser downloads are not used)
if [[ ",$EXTRAS," == *",test,"* ]]; then
  command -v chromium >/dev/null 2>&1 || missing+=(chromium)
fi
if [ "${1:-}" = "--check" ]; then   # list what would be installed, install nothing
  echo "missing: ${missing[*]:-none}"
  exit 0
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing system libraries: ${missing[*]}" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
stamp="$VENV/.somgen-installed${EXTRAS:+-${EXTRAS//,/-}}"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  "$VENV/bin/python" -m pip install -q --upgrade pip
  if [[ ",$EXTRAS," == *",learn,"* ]]; then
    # torch 2.13.0 exactly: the CPU wheel (a range would let pip take a multi-GB CUDA build)
    "$VENV/bin/python" -m pip install -q "torch==2.13.0"
  fi
  "$VENV/bin/python" -m pip install -q -e ".${EXTRAS:+[$EXTRAS]}"
  touch "$stamp"
fi
"$VENV/bin/python" -c "import open3d, somgen" >/dev/null
