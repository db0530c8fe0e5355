#!/usr/bin/env bash
# Install what insfusion needs on a Debian machine, and the package itself into a virtual
# environment in the clone (.venv), so that Debian's own python3 (PEP 668) works as well as any
# other; as root, or as a user with sudo for the system packages.
#   system (apt):  Eigen, doctest, CMake, Ninja, g++, python3-venv, python3-dev
#   .venv:         made with $PYTHON (default: the first python3 on PATH); reused while it works
#   the package:   built once as a wheel (build/dist), installed into .venv with its test extras
# Afterwards: `source .venv/bin/activate`, then `insfusion ...` and `python -c "import insfusion"`.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""
[ "$(id -u)" = 0 ] || SUDO=sudo
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends \
  libeigen3-dev doctest-dev cmake ninja-build g++ python3-venv python3-dev >/dev/null

PYTHON="${PYTHON:-python3}"
if ! .venv/bin/python -c "import sys" >/dev/null 2>&1; then
  rm -rf .venv
  "$PYTHON" -m venv .venv
fi
PIP=".venv/bin/python -m pip --disable-pip-version-check -q"
$PIP install "pip>=23.1" "scikit-build-core>=0.10" "pybind11>=2.12"
rm -rf build/dist
$PIP wheel --no-deps --no-build-isolation --wheel-dir build/dist .
wheel=$(ls build/dist/insfusion-*.whl)
$PIP install --force-reinstall --no-deps "$wheel"
$PIP install "${wheel}[test,dask]"
echo "installed $(basename "$wheel") into $(pwd)/.venv (source .venv/bin/activate)"
