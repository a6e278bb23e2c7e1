#!/usr/bin/env bash
# Set up (or bring up to date) the project environment in .venv: system library, Python packages,
# Depth Anything 3 without its conflicting pins. Idempotent: does nothing when the stamp is current.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PYTHON=${PYTHON:-python3.11}
stamp_key=$(cat pyproject.toml scripts/setup-env.sh | sha256sum | cut -c1-16)
stamp="$VENV/.rigor-env-$stamp_key"
[ -f "$stamp" ] && exit 0

# open3d needs libusb-1.0 at import time.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "setup: installing system library libusb-1.0-0" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq >/dev/null && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

# The report and viewer tests look at the pages in headless Chromium (tests/chromium_helpers.py).
if ! command -v chromium >/dev/null 2>&1; then
  echo "setup: installing chromium (headless browser of the report and viewer tests)" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq >/dev/null && $SUDO apt-get install -y -qq chromium >/dev/null
fi

# The deployment test runs Prefect on a throwaway PostgreSQL, as deploy/compose.yaml does
# (tests/flows/postgres_cluster.py): it needs the server's initdb and pg_ctl from Debian's package.
if ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then
  echo "setup: installing postgresql (the database of the deployment test)" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq >/dev/null
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >/dev/null
fi

command -v "$PYTHON" >/dev/null || { echo "setup: $PYTHON not found (Python 3.11 is required)" >&2; exit 1; }
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --upgrade "pip>=24" 2>/dev/null || true
"$VENV/bin/python" -m pip install -q -e '.[da3,dev]'
# depth-anything-3 declares numpy<2, xformers, opencv-python, ...: install it alone and rely on the
# modules its API imports, which the [da3] extra provides (README, "Environment").
"$VENV/bin/python" -m pip install -q --no-deps depth-anything-3==0.1.1
rm -f "$VENV"/.rigor-env-*
touch "$stamp"
echo "setup: environment ready in $VENV" >&2
