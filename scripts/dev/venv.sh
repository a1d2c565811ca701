# Sourced by the set-up scripts: per-Blender-version virtual environments with the bpy wheel.
#   venv_for 4.2   -> prints the python of .venv-bl42, creating it when missing
declare -A BPY=([4.2]="bpy==4.2.23 numpy==1.26.4" [4.5]="bpy==4.5.15" [5.0]="bpy==5.0.1" [5.3]="bpy==5.3.0")
declare -A PY=([4.2]=3.11 [4.5]=3.11 [5.0]=3.11 [5.3]=3.13)

find_python() {   # find_python 3.11 -> path of a python3.11
  local v=$1 p
  for p in "$(command -v "python$v" || true)" "$HOME"/.pyenv/versions/"$v"*/bin/python"$v"; do
    # a pyenv shim exists on PATH even when that version is not active: it must really run
    if [ -n "$p" ] && [ -x "$p" ] && "$p" -c "import sys" 2>/dev/null; then echo "$p"; return 0; fi
  done
  echo "error: Python $v not found (install it or put python$v on PATH)" >&2
  return 1
}

venv_for() {
  local v=$1 dir=".venv-bl${1/./}"
  [ -n "${BPY[$v]:-}" ] || { echo "unknown Blender version $v (use 4.2 4.5 5.0 5.3)" >&2; return 2; }
  if [ ! -x "$dir/bin/python" ] || ! "$dir/bin/python" -c "import bpy, pytest, ezc3d, ray" 2>/dev/null; then
    echo "setting up $dir (Blender $v as the bpy wheel)..." >&2
    local python
    python=$(find_python "${PY[$v]}") || return 1
    "$python" -m venv "$dir" >&2 || return 1
    "$dir/bin/python" -m pip install --quiet --disable-pip-version-check --no-cache-dir ${BPY[$v]} pytest \
      -r scripts/dev/evaluation-requirements.txt -r scripts/dev/cluster-requirements.txt >&2 \
      || return 1
  fi
  echo "$dir/bin/python"
}
