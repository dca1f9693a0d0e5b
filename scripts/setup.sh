#!/usr/bin/env bash
# One set-up path for everything (README commands, CI, benchmarks):
#   1. checks the system tools (python3 >= 3.11, cmake, C/C++ compiler);
#   2. creates .venv and installs requirements.txt (exact pins, ROS 2 Kilted wheels included);
#   3. builds and installs the three ROS packages into .venv with colcon (merge install,
#      symlink install, as a ROS user would: `colcon build`), so `ros2 run`'s lookup works.
#   4. compiles the learner's numba kernels once into numba's on-disk cache.
# Idempotent: each step is skipped when its inputs (hashed) did not change.
# Usage: scripts/setup.sh [--force]      (--force redoes every step)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMPS="$VENV/.ibrl-stamps"      # requirements stamp; the build stamp lives in build/
FORCE=0
[[ "${1:-}" == "--force" ]] && FORCE=1

say() { printf '[setup] %s\n' "$*" >&2; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

# --- 1. system tools ---------------------------------------------------------------------
missing=()
PYTHON="${PYTHON:-python3}"
command -v "$PYTHON" >/dev/null 2>&1 || missing+=("python3 (3.11)")
command -v cmake >/dev/null 2>&1 || missing+=("cmake (>= 3.16)")
command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || missing+=("a C compiler (gcc)")
command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 || missing+=("a C++ compiler (g++)")
if ((${#missing[@]})); then
  die "missing system tools: ${missing[*]}. On Debian/Ubuntu: apt-get install python3 python3-venv cmake g++"
fi
pyver="$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
[[ "$pyver" == "3.11" ]] || die "python3 is $pyver; the ROS 2 Kilted wheels pinned here are cp311: set PYTHON=/path/to/python3.11"

hash_of() { (cd "$ROOT" && find "$@" -type f ! -name '*.pyc' ! -path '*/__pycache__/*' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1); }
stamp_ok() { [[ $FORCE == 0 && -f "$STAMPS/$1" && "$(cat "$STAMPS/$1")" == "$2" ]]; }

# --- 2. virtual environment and pinned packages -----------------------------------------
if [[ ! -x "$VENV/bin/python" ]]; then
  say "creating $VENV"
  "$PYTHON" -m venv "$VENV" || die "could not create the venv (Debian: apt-get install python3-venv)"
fi
mkdir -p "$STAMPS"
# colcon's symlink install points into build/: after `rm -rf build` those links dangle and
# confuse pip, so drop them (step 3 then rebuilds, since its stamp lived in build/ too).
find "$VENV" -xtype l -delete 2>/dev/null || true
find "$VENV"/lib/python3*/site-packages -maxdepth 1 -name "*.egg-info" -type d -empty -delete 2>/dev/null || true
req_hash="$(hash_of requirements.txt)"
if ! stamp_ok requirements "$req_hash"; then
  say "installing pinned packages (first time: about 1-2 minutes, ~1 GB)"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$ROOT/requirements.txt" \
    || die "pip install failed; the previous .venv is unchanged where pip did not get to. To start clean: rm -rf .venv build && scripts/setup.sh"
  echo "$req_hash" > "$STAMPS/requirements"
fi
# experiment-only packages (stable-baselines3 + CPU torch, for bench/experiments/peers.py and
# forgetting.py; ray, for every bench/experiments sweep): the CPU torch wheel comes from
# /opt/wheels (WHEELS=... to point elsewhere); --no-deps because every dependency is pinned
# (see the file's header)
WHEELS="${WHEELS:-/opt/wheels}"
exp_hash="$(hash_of requirements-experiments.txt)-$req_hash"
if ! stamp_ok experiments "$exp_hash"; then
  compgen -G "$WHEELS/torch-2.13.0+cpu-*.whl" >/dev/null \
    || die "requirements-experiments.txt pins torch==2.13.0+cpu, whose wheel is not in $WHEELS (expected $WHEELS/torch-2.13.0+cpu-cp311-cp311-manylinux_2_28_x86_64.whl; set WHEELS=/dir/with/it)"
  say "installing the experiment packages (stable-baselines3, ray, CPU torch from $WHEELS)"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    --find-links "$WHEELS" -r "$ROOT/requirements-experiments.txt" \
    || die "pip install of requirements-experiments.txt failed"
  echo "$exp_hash" > "$STAMPS/experiments"
fi

# --- 3. colcon build of the ROS packages into the venv -----------------------------------
# The Python packages are symlink-installed, so edits to their modules need no rebuild;
# only the interface definitions and the package manifests are hashed.
src_hash="$(hash_of src/ibrl_msgs src/highway_sim/setup.py src/highway_sim/setup.cfg src/highway_sim/package.xml src/ibrl_controller/setup.py src/ibrl_controller/setup.cfg src/ibrl_controller/package.xml)-$req_hash"
if ! [[ $FORCE == 0 && -f "$ROOT/build/.packages-stamp" && "$(cat "$ROOT/build/.packages-stamp")" == "$src_hash" ]]; then
  mkdir -p "$ROOT/build"
  say "building ibrl_msgs, highway_sim, ibrl_controller with colcon (about 30 s)"
  (
    export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV"
    cd "$ROOT"
    colcon --log-base build/log build --base-paths src --build-base build --install-base "$VENV" \
      --merge-install --symlink-install --event-handlers console_cohesion- summary+ \
      --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DCMAKE_BUILD_TYPE=Release >build/colcon.log 2>&1
  ) || { tail -n 40 "$ROOT/build/colcon.log" >&2 || true
         die "colcon build failed (full log: build/colcon.log). The previously installed packages in .venv are still usable; to start clean: rm -rf build .venv && scripts/setup.sh"; }
  echo "$src_hash" > "$ROOT/build/.packages-stamp"
fi
# --- 4. compile the learner's numba kernels into numba's on-disk cache -------------------
# Without it the first process that starts a learner compiles them (30-75 s). numba notices
# a change in a kernel's own file but not in another file's helper it calls or inlines
# (kdtree.py's), so when any learner source changed the cached kernels are dropped first:
# next to src/ (tests, benchmarks) and next to build/'s links (ros2 run, the ibrl CLI).
jit_hash="$(hash_of src/ibrl_controller/ibrl_controller/learner)-$req_hash"
if ! stamp_ok numba "$jit_hash"; then
  for d in src build; do
    [[ -d "$ROOT/$d/ibrl_controller/ibrl_controller/learner" ]] || continue
    find "$ROOT/$d/ibrl_controller/ibrl_controller/learner" -path '*/__pycache__/*' \
      \( -name '*.nbi' -o -name '*.nbc' \) -delete 2>/dev/null || true
  done
  say "compiling the learner's numba kernels (first time: about 30-75 s)"
  (source "$ROOT/scripts/env.sh" >/dev/null 2>&1 && python -m ibrl_controller.learner.compile_cache) \
    || die "compiling the learner kernels failed (python -m ibrl_controller.learner.compile_cache)"
  echo "$jit_hash" > "$STAMPS/numba"
fi
say "ready: source scripts/env.sh to use the workspace"
