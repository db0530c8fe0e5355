#!/usr/bin/env bash
# The whole test suite: C++ unit tests and the find_package consumers (ctest: against this build
# and against the pip-installed wheel), then pytest, all with the clone's .venv. The C++ tests are
# built in the wheel's own CMake tree (tools/install.sh with INSFUSION_WITH_TESTS=1).
set -euo pipefail
cd "$(dirname "$0")/.."
INSFUSION_WITH_TESTS=1 bash tools/install.sh
ctest --test-dir build/wheel --output-on-failure
.venv/bin/python -m pytest -q -rs -n auto tests   # one worker per core (pytest-xdist)
