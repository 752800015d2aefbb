#!/usr/bin/env bash
# The main job, from a fresh clone: set up, then the whole pipeline on a small Lift default:
# collect -> render -> pretrain landmarks -> probe -> encode -> train IRIS on landmarks ->
# evaluate with live rendering -> report. Outputs go to runs/quickstart/ (override: OUT=dir ./run.sh).
# Rerun after an interruption: every step resumes or skips what is done.
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
OUT=${OUT:-runs/quickstart}
DEMOS=${DEMOS:-20}
LANDMARK_STEPS=${LANDMARK_STEPS:-300}
CAMERA=${CAMERA:-frontview_framed}   # or robosuite's frontview
mkdir -p "$OUT"
PY=.venv/bin/python
[ -f "$OUT/demos.hdf5" ] || $PY scripts/collect_demos.py --task lift --num-demos "$DEMOS" --out "$OUT/demos.hdf5"
$PY scripts/dataset_info.py --dataset "$OUT/demos.hdf5"
[ -f "$OUT/frames.hdf5" ] || $PY scripts/render_images.py --dataset "$OUT/demos.hdf5" --out "$OUT/frames.hdf5" --camera "$CAMERA"
[ -f "$OUT/frames.png" ] || $PY scripts/contact_sheet.py --dataset "$OUT/frames.hdf5" --out "$OUT/frames.png" --camera "$CAMERA"
[ -f "$OUT/landmarks/landmarks.ckpt" ] ||
    $PY scripts/pretrain_landmarks.py --dataset "$OUT/frames.hdf5" --out "$OUT/landmarks" --max-steps "$LANDMARK_STEPS"
[ -f "$OUT/landmarks/probe.md" ] ||
    $PY scripts/probe_landmarks.py --ckpt "$OUT/landmarks/landmarks.ckpt" --dataset "$OUT/frames.hdf5"
[ -f "$OUT/encoded.hdf5" ] ||
    $PY scripts/encode_landmarks.py --ckpt "$OUT/landmarks/landmarks.ckpt" --dataset "$OUT/frames.hdf5" --out "$OUT/encoded.hdf5"
$PY scripts/run_experiment.py --config configs/experiments/quickstart.yaml --out "$OUT/experiment" \
    --set "dataset=$OUT/encoded.hdf5" --set "landmark_ckpt=$OUT/landmarks/landmarks.ckpt"
echo "done. Look at: $OUT/landmarks/landmarks.png (landmarks), $OUT/landmarks/probe.md (probe)," \
     "$OUT/experiment/report.md (Table I), $OUT/experiment/train/iris/seed_0/final/videos/ (rollouts)"
