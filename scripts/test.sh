#!/usr/bin/env bash
# The whole test suite: lint, format check, then pytest. Fails if no test ran.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -d .venv ] && . .venv/bin/activate
ruff check .
ruff format --check .
bash scripts/typecheck.sh
# pytest exits 5 when it collects nothing: that is a failure here too.
python -m pytest "$@"
