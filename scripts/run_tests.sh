#!/usr/bin/env bash
# Set up and run the whole test suite on a fresh machine:
#   scripts/run_tests.sh [4.2 4.5 5.0 5.3]     (default: all four supported Blender lines)
# Each Blender version gets its own virtual environment (.venv-bl<version>, the bpy wheel
# from PyPI) and runs blender_tests/ against the installed extension; then the training
# pipeline's smoke test runs in .venv-train (PyTorch, training only).
# Exits non-zero when any test fails or when no test ran.
set -euo pipefail
cd "$(dirname "$0")/.."

declare -A BPY=([4.2]="bpy==4.2.23 numpy==1.26.4" [4.5]="bpy==4.5.15" [5.0]="bpy==5.0.1" [5.3]="bpy==5.3.0")
declare -A PY=([4.2]=3.11 [4.5]=3.11 [5.0]=3.11 [5.3]=3.13)

find_python() {   # find_python 3.11 -> path of a python3.11
  local v=$1 p
  for p in "$(command -v "python$v" || true)" "$HOME"/.pyenv/versions/"$v"*/bin/python"$v"; do
    if [ -n "$p" ] && [ -x "$p" ]; then echo "$p"; return 0; fi
  done
  echo "error: Python $v not found (install it or put python$v on PATH)" >&2
  return 1
}

venv_for() {      # venv_for 4.2 -> prints the venv's python, creating it when missing
  local v=$1 dir=".venv-bl${1/./}"
  if [ ! -x "$dir/bin/python" ] || ! "$dir/bin/python" -c "import bpy, pytest" 2>/dev/null; then
    "$(find_python "${PY[$v]}")" -m venv "$dir" >&2
    "$dir/bin/python" -m pip install --quiet --disable-pip-version-check ${BPY[$v]} pytest >&2
  fi
  echo "$dir/bin/python"
}

versions=("$@")
[ ${#versions[@]} -gt 0 ] || versions=(4.2 4.5 5.0 5.3)
status=0
for v in "${versions[@]}"; do
  [ -n "${BPY[$v]:-}" ] || { echo "unknown Blender version $v (use 4.2 4.5 5.0 5.3)" >&2; exit 2; }
  echo "=== Blender $v ==="
  python=$(venv_for "$v")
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
    .venv-train/bin/python -m pip install --quiet --disable-pip-version-check -r scripts/training/requirements.txt
  fi
  .venv-train/bin/python scripts/training/smoke_test.py || status=1
fi
exit $status
