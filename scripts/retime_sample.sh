#!/usr/bin/env bash
# The main job on a sample rig, set-up included: detect the right-foot contacts of the
# irregular metarig walk and write an exactly periodic copy (plus a tempo-locked one).
#   scripts/retime_sample.sh [OUTPUT_DIR]        (default: out/)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/dev/venv.sh
python=$(venv_for 4.2)
out=${1:-out}
"$python" scripts/batch_retime.py sample_rigs/metarig_walk.blend --detect \
    --output-dir "$out" --report "$out/report.json" --overwrite
"$python" scripts/batch_retime.py sample_rigs/dance_step.blend --detect --bpm 128 \
    --output-dir "$out/bpm128" --report "$out/bpm128/report.json" --overwrite
echo "periodic actions written to $out/ (report: $out/report.json)"
