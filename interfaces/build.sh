#!/usr/bin/env bash
# Builds the interface packages under interfaces/ (today only tf2_msgs, which is not on PyPI) with
# the venv's rosidl toolchain and installs them into the venv prefix, where the ros-* wheels put
# theirs: libraries in $VENV/lib, the Python package in site-packages, share/<pkg> with the ament
# index. Needs cmake and a C/C++ compiler on the machine.
# Usage: interfaces/build.sh [VENV]   (default .venv)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$(cd "${1:-.venv}" && pwd)"
python="$venv/bin/python"
jobs="${JOBS:-$(nproc 2>/dev/null || echo 2)}"

for tool in cmake cc c++; do
  command -v "$tool" >/dev/null || { echo "interfaces/build.sh: $tool not found (needed to build interfaces/)" >&2; exit 1; }
done
generator="Unix Makefiles"
command -v ninja >/dev/null && generator=Ninja

# the venv's python re-executes itself with $venv/lib on LD_LIBRARY_PATH (ros_wheels_bootstrapper);
# the build needs the same path for the generators and for nothing else of the shell's environment
export AMENT_PREFIX_PATH="$venv"
export CMAKE_PREFIX_PATH="$venv"
export LD_LIBRARY_PATH="$venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export PATH="$venv/bin:$PATH"

build="$(mktemp -d "${TMPDIR:-/tmp}/interfaces-build.XXXXXX")"
trap 'rm -rf "$build"' EXIT

for pkg in tf2_msgs; do
  cmake -S "$here/$pkg" -B "$build/$pkg" -G "$generator" \
    -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_INSTALL_PREFIX="$venv" \
    -DCMAKE_PREFIX_PATH="$venv" \
    -DPython3_EXECUTABLE="$python" \
    -DPython3_FIND_VIRTUALENV=ONLY \
    -DBUILD_TESTING=OFF \
    '-DCMAKE_INSTALL_RPATH=$ORIGIN;$ORIGIN/../../..' \
    -Wno-dev >"$build/$pkg.log" 2>&1 || { cat "$build/$pkg.log" >&2; exit 1; }
  cmake --build "$build/$pkg" -j "$jobs" >>"$build/$pkg.log" 2>&1 || { cat "$build/$pkg.log" >&2; exit 1; }
  cmake --install "$build/$pkg" >>"$build/$pkg.log" 2>&1 || { cat "$build/$pkg.log" >&2; exit 1; }
  echo "interfaces: $pkg installed into $venv"
done
