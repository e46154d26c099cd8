#!/usr/bin/env bash
# One-command set-up: Python 3.11 venv with the pinned ROS 2 Kilted wheels and tools, the CMake
# path fix the wheels need, and a colcon build of ros2_ws. Idempotent and quick when nothing changed.
# Safe to start twice at once: the checkout's set-up runs under an exclusive flock
# (ros2_ws/.setup.lock), the venv's steps under the venv's own lock, every marker is written
# atomically after its step succeeded, so a failed or killed set-up is redone by the next run.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
LOCK="$ROOT/scripts/requirements.lock"
WS="$ROOT/ros2_ws"
say() { printf '[setup] %s\n' "$*" >&2; }
die() { printf 'setup: %s\n' "$*" >&2; exit 1; }
# marker FILE VALUE: write VALUE to FILE atomically (a reader sees the old or the new value).
marker() { printf '%s\n' "$2" > "$1.tmp.$$" && mv -f "$1.tmp.$$" "$1"; }

PY="${READHESION_PYTHON:-$(command -v python3.11 || true)}"
[ -n "$PY" ] || die "python3.11 not found (the ROS 2 wheels are cp311 only); install python3.11 python3.11-venv python3.11-dev"
for tool in cmake g++ make flock; do
  command -v "$tool" >/dev/null || die "$tool not found; install cmake g++ make util-linux"
done

exec 8>"$WS/.setup.lock" || die "cannot create the lock $WS/.setup.lock (read-only checkout?)"
if ! flock -n 8; then
  say "another set-up of this checkout is running: waiting for it"
  flock 8
fi

# 1. venv with the pinned packages, reinstalled only when the lock file changes; 2. the CMake
#    fix. The lock file's sha is written last, so a set-up killed half-way is redone in full.
lock_sum="$(sha256sum "$LOCK" | cut -d' ' -f1)"
venv_ready() {
  [ -x "$VENV/bin/python" ] && [ -f "$VENV/.cmake-fixed" ] \
    && [ "$(cat "$VENV/.lock.sha256" 2>/dev/null)" = "$lock_sum" ]
}
if ! venv_ready; then
  if [ ! -x "$VENV/bin/python" ]; then
    say "creating $VENV with $PY"
    "$PY" -m venv "$VENV" || die "could not create the venv (on Debian: apt install python3.11-venv)"
  fi
  # A venv shared by several checkouts (a symlink) gets its own lock.
  exec 9>"$VENV/.setup.lock" || die "cannot create the lock $VENV/.setup.lock"
  flock 9
  if ! venv_ready; then
    rm -f "$VENV/.cmake-fixed"
    if [ "$(cat "$VENV/.lock.sha256" 2>/dev/null)" != "$lock_sum" ]; then
      say "installing pinned packages from scripts/requirements.lock"
      # Some machines' pip configuration names extra index folders that do not exist; pip
      # warns once per package about each, which buries real errors.
      "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$LOCK" 2>&1 \
        | grep -v "^WARNING: Location 'file://.*' is ignored" >&2 || true
      "$VENV/bin/python" -c "import rclpy, numba, rosbags, foxglove, websockets, dask.distributed, pyarrow, tqdm" \
        || die "pinned packages did not install (see the pip output above); run set-up again"
    fi
    # The wheels' exported CMake files name the wheel builder's Python paths: point them at
    # ours (idempotent: a second pass finds nothing to replace).
    include_dir="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
    site_dir="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
    { grep -l '/opt/python/cp311-cp311' "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true; } \
      | while read -r f; do
        sed -i -e "s#/opt/python/cp311-cp311/include/python3.11#${include_dir}#g" \
               -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages#${site_dir}#g" "$f"
      done || die "could not fix the wheels' CMake paths in $VENV/share"
    marker "$VENV/.cmake-fixed" "$lock_sum"
    marker "$VENV/.lock.sha256" "$lock_sum"
  fi
  exec 9>&-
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
  rm -f "$WS/install/.build.sha256"
  (
    export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH"
    export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
    cd "$WS"
    colcon --log-base log build --symlink-install --event-handlers console_direct- \
      --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" \
      > "$WS/log/last_build.txt" 2>&1 || { tail -40 "$WS/log/last_build.txt" >&2; exit 1; }
  ) || die "colcon build failed (full log: ros2_ws/log/last_build.txt); the next set-up builds again"
  for msg_dir in "$WS"/src/*/msg; do
    [ -d "$msg_dir" ] || continue
    pkg="$(basename "$(dirname "$msg_dir")")"
    marker "$WS/build/$pkg/.msg_names" "$(cd "$msg_dir" && ls ./*.msg | sort | sha256sum | cut -d' ' -f1)"
  done
  marker "$WS/install/.build.sha256" "$build_sum"
fi
[ -n "${READHESION_SETUP_QUIET:-}" ] || say "ready"
