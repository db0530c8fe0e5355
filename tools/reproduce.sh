#!/usr/bin/env bash
# The README's main command: install, then reproduce the report's Table 1 with a few runs of every
# driving mode (3 runs x 5 modes of 30 minutes, each with the smoother and the report's 15-state filter
# beside the default: about 65 s of computing on 2 cores, plus the install)
# and write the report (report/report.md with figures) and report/table1.json.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install.sh
.venv/bin/insfusion reproduce --runs 3 --jobs "${JOBS:-2}" --report report --json report/table1.json "$@"
