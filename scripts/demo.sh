#!/usr/bin/env bash
# The main job: set-up (idempotent), then `ibrl demo` (train on the default track, evaluate,
# record a bag, write a Rerun recording and a learning-curve plot). Extra args go to ibrl demo.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
cd "$ROOT"
exec ibrl demo "$@"
