#!/usr/bin/env bash
# Install what insfusion needs on a Debian machine, and the package itself into a virtual
# environment in the clone (.venv), so that Debian's own python3 (PEP 668) works as well as any
# other; as root, or as a user with sudo for the system packages.
#   system (apt):  Eigen, doctest, CMake, Ninja, clang and g++ (its C++ library), python3-venv,
#                  python3-dev
#   the compiler:  $CXX, default clang++: it compiles the core's Eigen templates in half the time
#                  g++ takes (5.7 against 11 min for the wheel and the C++ tests on 2 cores), and
#                  its code runs as fast (README, Dependencies); CXX=g++ works as well
#   .venv:         made with $PYTHON (default: the first python3 on PATH); reused while it works
#   the package:   built once as a wheel (build/dist), installed into .venv with its test extras
# INSFUSION_WITH_TESTS=1 (tools/run_tests.sh) builds the C++ unit tests in the same CMake tree
# (build/wheel), so that ctest runs on the very library the wheel carries without a second build.
# Afterwards: `source .venv/bin/activate`, then `insfusion ...` and `python -c "import insfusion"`.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""
[ "$(id -u)" = 0 ] || SUDO=sudo
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends \
  libeigen3-dev doctest-dev cmake ninja-build clang g++ python3-venv python3-dev >/dev/null
export CXX="${CXX:-clang++}"

PYTHON="${PYTHON:-python3}"
if ! .venv/bin/python -c "import sys" >/dev/null 2>&1; then
  rm -rf .venv
  "$PYTHON" -m venv .venv
fi
PIP=".venv/bin/python -m pip --disable-pip-version-check -q"
$PIP install "pip>=23.1" "scikit-build-core>=0.10" "pybind11>=2.12"
settings=()
if [ "${INSFUSION_WITH_TESTS:-0}" = 1 ]; then
  settings+=(--config-settings=cmake.define.INSFUSION_BUILD_TESTS=ON
             "--config-settings=cmake.define.INSFUSION_TEST_PYTHON=$(pwd)/.venv/bin/python")
fi
rm -rf build/dist
$PIP wheel --no-deps --no-build-isolation ${settings[@]+"${settings[@]}"} --wheel-dir build/dist .
wheel=$(ls build/dist/insfusion-*.whl)
$PIP install --force-reinstall --no-deps "$wheel"
$PIP install "${wheel}[test,dask]"
echo "installed $(basename "$wheel") into $(pwd)/.venv (source .venv/bin/activate)"
