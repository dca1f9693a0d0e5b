#!/usr/bin/env bash
# The test command: set-up (idempotent), lint and format check, then the whole pytest suite.
# Extra arguments go to pytest, e.g. scripts/test.sh -k sim -x, or -m "not ros" for the
# tests that start no ROS node (the marker is enforced by test/conftest.py)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
cd "$ROOT"
echo "[test] ruff check, ruff format --check"
ruff check .
ruff format --check .  # the code is as `ruff format .` leaves it (statements marked fmt: skip aside)
echo "[test] pytest"
exec python -m pytest "$@"
