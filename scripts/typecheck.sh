#!/usr/bin/env bash
# Type-check the package as it installs: one import name, sdi_hw, with the layers' folders
# (drivers/, executive/, calibration/, fakes/) under it. mypy does not run the editable
# install's import hook, so the layout is laid out as symlinks in a temporary folder.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
mkdir "$stage/sdi_hw"
for f in "$root"/sdi_hw/*; do ln -s "$f" "$stage/sdi_hw/"; done
for layer in drivers executive calibration fakes; do ln -s "$root/$layer" "$stage/sdi_hw/$layer"; done
cd "$stage"
python -m mypy --config-file "$root/pyproject.toml" --cache-dir "$root/.mypy_cache" -p sdi_hw "$@"
