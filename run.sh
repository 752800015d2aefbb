#!/usr/bin/env bash
# The main job, from a fresh clone: set up, then run the pipeline on a small default.
# For now the pipeline is what exists: a small Lift dataset collected and rendered to frames,
# and a picture of them. Outputs go to runs/quickstart/ (override: OUT=dir ./run.sh).
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
OUT=${OUT:-runs/quickstart}
mkdir -p "$OUT"
PY=.venv/bin/python
$PY scripts/collect_demos.py --task lift --num-demos 3 --steps 60 --policy random --out "$OUT/demos.hdf5"
$PY scripts/render_images.py --dataset "$OUT/demos.hdf5" --out "$OUT/frames.hdf5"
$PY scripts/contact_sheet.py --dataset "$OUT/frames.hdf5" --out "$OUT/frames.png"
echo "done: $OUT/frames.hdf5 and $OUT/frames.png"
