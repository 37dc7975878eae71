#!/usr/bin/env bash
# Set up a virtual environment (once) and run the main job.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/sdi ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e '.[test]'
fi
exec .venv/bin/sdi run "$@"
