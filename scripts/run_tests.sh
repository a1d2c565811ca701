#!/usr/bin/env bash
# Set up and run the whole test suite on a fresh machine:
#   scripts/run_tests.sh [4.2 4.5 5.0 5.3]     (default: all four supported Blender lines)
# Each Blender version gets its own virtual environment (.venv-bl<version>, the bpy wheel
# from PyPI) and runs blender_tests/ against the installed extension; then the training
# pipeline's smoke test runs in .venv-train (PyTorch, training only).
# pip keeps no download cache (PyTorch and its CUDA wheels alone are ~4 GB).
# Exits non-zero when any test fails or when no test ran.
set -euo pipefail
cd "$(dirname "$0")/.."

source scripts/dev/venv.sh

versions=("$@")
[ ${#versions[@]} -gt 0 ] || versions=(4.2 4.5 5.0 5.3)
status=0
for v in "${versions[@]}"; do
  echo "=== Blender $v ==="
  python=$(venv_for "$v") || exit 2
  set +e
  "$python" -m pytest -q blender_tests
  code=$?
  set -e
  if [ $code -eq 5 ]; then echo "no tests ran on Blender $v" >&2; status=1
  elif [ $code -ne 0 ]; then status=1; fi
done

if [ -f scripts/training/smoke_test.py ]; then
  echo "=== training smoke test ==="
  if [ ! -x .venv-train/bin/python ] || ! .venv-train/bin/python -c "import torch, onnxruntime" 2>/dev/null; then
    "$(find_python 3.11)" -m venv .venv-train
    .venv-train/bin/python -m pip install --quiet --disable-pip-version-check --no-cache-dir -r scripts/training/requirements.txt
  fi
  .venv-train/bin/python scripts/training/smoke_test.py || status=1
fi
exit $status
