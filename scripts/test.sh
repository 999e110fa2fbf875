#!/usr/bin/env bash
# Run the whole test suite (host C, ARM cross builds, QEMU and the browser test included).
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/python -m pytest -n 2 --dist worksteal -q --durations=15 tests "$@"
