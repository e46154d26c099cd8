#!/usr/bin/env bash
# One-command set-up: Python 3.11 venv with the pinned ROS 2 Kilted wheels and tools, the CMake
# path fix the wheels need, and a colcon build of ros2_ws. Idempotent and quick when nothing changed.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
LOCK="$ROOT/scripts/requirements.lock"
WS="$ROOT/ros2_ws"
say() { printf '[setup] %s\n' "$*" >&2; }
die() { printf 'setup: %s\n' "$*" >&2; exit 1; }

PY="${READHESION_PYTHON:-$(command -v python3.11 || true)}"
[ -n "$PY" ] || die "python3.11 not found (the ROS 2 wheels are cp311 only); install python3.11 python3.11-venv python3.11-dev"
for tool in cmake g++ make; do
  command -v "$tool" >/dev/null || die "$tool not found; install cmake g++ make (needed to build readhesion_msgs)"
done

# 1. venv with the pinned packages, reinstalled only when the lock file changes.
lock_sum="$(sha256sum "$LOCK" | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV with $PY"
  "$PY" -m venv "$VENV" || die "could not create the venv (on Debian: apt install python3.11-venv)"
fi
if [ "$(cat "$VENV/.lock.sha256" 2>/dev/null)" != "$lock_sum" ]; then
  say "installing pinned packages from scripts/requirements.lock"
  # Some machines' pip configuration names extra index folders that do not exist; pip warns
  # once per package about each, which buries real errors.
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$LOCK" 2>&1 \
    | grep -v "^WARNING: Location 'file://.*' is ignored" >&2 || true
  "$VENV/bin/python" -c "import rclpy, numba, rosbags, foxglove, websockets, dask.distributed, pyarrow, tqdm" \
    || die "pinned packages did not install (see the pip output above)"
  echo "$lock_sum" > "$VENV/.lock.sha256"
  rm -f "$VENV/.cmake-fixed"
fi

# 2. The wheels' exported CMake files name the wheel builder's Python paths: point them at ours.
if [ ! -f "$VENV/.cmake-fixed" ]; then
  include_dir="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
  site_dir="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  { grep -l '/opt/python/cp311-cp311' "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true; } | while read -r f; do
    sed -i -e "s#/opt/python/cp311-cp311/include/python3.11#${include_dir}#g" \
           -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages#${site_dir}#g" "$f"
  done
  touch "$VENV/.cmake-fixed"
fi

# 3. colcon build, skipped when no build input changed (Python sources are symlinked, so edits
#    to modules need no rebuild; package manifests, messages and installed data files do).
build_sum="$(cd "$WS/src" && find . \( -name package.xml -o -name setup.py -o -name setup.cfg \
  -o -name CMakeLists.txt -o -name '*.msg' -o -path '*/resource/*' -o -path '*/scenarios/*' \
  -o -path '*/share/*' -o -path '*/sweeps/*' \) \
  -type f -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$WS/install/.build.sha256" 2>/dev/null)" != "$build_sum" ]; then
  say "colcon build in ros2_ws"
  # A symlink-install keeps links to data files that were removed from the sources (a built-in
  # scenario deleted, say); colcon then refuses to copy them. Dangling links are dropped first.
  for tree in "$WS/build" "$WS/install"; do
    [ -d "$tree" ] && find "$tree" -xtype l -delete
  done
  # rosidl's incremental build keeps the generated code of a removed message (the type support
  # library then fails to load): a package whose set of .msg files changed is built afresh.
  for msg_dir in "$WS"/src/*/msg; do
    [ -d "$msg_dir" ] || continue
    pkg="$(basename "$(dirname "$msg_dir")")"
    names="$(cd "$msg_dir" && ls ./*.msg | sort | sha256sum | cut -d' ' -f1)"
    if [ -d "$WS/build/$pkg" ] && [ "$(cat "$WS/build/$pkg/.msg_names" 2>/dev/null)" != "$names" ]; then
      rm -rf "${WS:?}/build/$pkg" "${WS:?}/install/$pkg"
    fi
  done
  mkdir -p "$WS/log"
  (
    export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH"
    export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
    cd "$WS"
    colcon --log-base log build --symlink-install --event-handlers console_direct- \
      --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" \
      > "$WS/log/last_build.txt" 2>&1 || { tail -40 "$WS/log/last_build.txt" >&2; exit 1; }
  ) || die "colcon build failed (full log: ros2_ws/log/last_build.txt)"
  for msg_dir in "$WS"/src/*/msg; do
    [ -d "$msg_dir" ] || continue
    pkg="$(basename "$(dirname "$msg_dir")")"
    (cd "$msg_dir" && ls ./*.msg | sort | sha256sum | cut -d' ' -f1) > "$WS/build/$pkg/.msg_names"
  done
  echo "$build_sum" > "$WS/install/.build.sha256"
fi
[ -n "${READHESION_SETUP_QUIET:-}" ] || say "ready"
