#!/usr/bin/env bash
# The main job, from a fresh clone: set up, then run the pipeline on a small default.
# For now the pipeline is what exists: a few scripted Lift demos collected, their statistics,
# the demos rendered to frames, and pictures. Outputs go to runs/quickstart/ (override: OUT=dir ./run.sh).
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
OUT=${OUT:-runs/quickstart}
mkdir -p "$OUT"
PY=.venv/bin/python
$PY scripts/collect_demos.py --task lift --num-demos 3 --out "$OUT/demos.hdf5"
$PY scripts/dataset_info.py --dataset "$OUT/demos.hdf5"
$PY scripts/render_images.py --dataset "$OUT/demos.hdf5" --out "$OUT/frames.hdf5"
$PY scripts/contact_sheet.py --dataset "$OUT/frames.hdf5" --out "$OUT/frames.png"
echo "done: $OUT/frames.hdf5, $OUT/frames.png, $OUT/demos_lengths.png"
