#!/usr/bin/env bash
# The whole test suite: C++ unit tests and the find_package consumers (ctest: against this build
# and against the pip-installed wheel), then pytest, all with the clone's .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install.sh
VENV_PYTHON="$(pwd)/.venv/bin/python"
cmake -S . -B build/ctest -G Ninja -DINSFUSION_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release \
  -DINSFUSION_TEST_PYTHON="$VENV_PYTHON" >/dev/null
cmake --build build/ctest
ctest --test-dir build/ctest --output-on-failure
"$VENV_PYTHON" -m pytest -q -rs tests
