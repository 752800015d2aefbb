#!/usr/bin/env bash
# The main job, from a fresh clone: set up, then the whole pipeline on a small Lift default:
# collect -> render -> encode -> probe the landmark encoder -> train IRIS on landmarks relative to the
# gripper + proprioception -> evaluate with live rendering -> report. The recipe of docs/results.md's
# Table I rows, smaller (fewer demos and steps). Outputs go to runs/quickstart/ (override: OUT=dir ./run.sh).
# ENCODER=train pretrains the landmark encoder here (LANDMARK_STEPS steps, CAMERA) instead of using the
# shipped one (results/landmarks/lift.ckpt, 2000 steps on 137 demos). OBS=image: landmarks only;
# OBS=image_proprio: landmarks + proprioception, without the offsets from the gripper.
# Rerun after an interruption: every step resumes or skips what is done.
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
OUT=${OUT:-runs/quickstart}
DEMOS=${DEMOS:-60}
ENCODER=${ENCODER:-results/landmarks/lift.ckpt}
LANDMARK_STEPS=${LANDMARK_STEPS:-300}
CAMERA=${CAMERA:-frontview_framed}   # with ENCODER=train; a given encoder renders its own camera
OBS=${OBS:-image_relative}
mkdir -p "$OUT"
PY=.venv/bin/python
[ -f "$OUT/demos.hdf5" ] || $PY scripts/collect_demos.py --task lift --num-demos "$DEMOS" --out "$OUT/demos.hdf5"
$PY scripts/dataset_info.py --dataset "$OUT/demos.hdf5"
if [ "$ENCODER" = train ]; then
    [ -f "$OUT/frames.hdf5" ] || $PY scripts/render_images.py --dataset "$OUT/demos.hdf5" --out "$OUT/frames.hdf5" --camera "$CAMERA"
    ENCODER=$OUT/landmarks/landmarks.ckpt
    [ -f "$ENCODER" ] || $PY scripts/pretrain_landmarks.py --dataset "$OUT/frames.hdf5" --out "$OUT/landmarks" --max-steps "$LANDMARK_STEPS"
else
    [ -f "$OUT/frames.hdf5" ] || $PY scripts/render_images.py --dataset "$OUT/demos.hdf5" --out "$OUT/frames.hdf5" --landmark-ckpt "$ENCODER"
fi
[ -f "$OUT/frames.png" ] || $PY scripts/contact_sheet.py --dataset "$OUT/frames.hdf5" --out "$OUT/frames.png"
[ -f "$OUT/encoded.hdf5" ] || $PY scripts/encode_landmarks.py --ckpt "$ENCODER" --dataset "$OUT/frames.hdf5" --out "$OUT/encoded.hdf5"
# on the encoded file, whose stored codes the probe reads instead of running the encoder over every frame again
[ -f "$OUT/probe.md" ] || $PY scripts/probe_landmarks.py --ckpt "$ENCODER" --dataset "$OUT/encoded.hdf5" --out "$OUT/probe.md"
$PY scripts/run_experiment.py --config configs/experiments/quickstart.yaml --out "$OUT/experiment" \
    --set "dataset=$OUT/encoded.hdf5" --set "landmark_ckpt=$ENCODER" --set "obs=$OBS"
echo "done. Look at: $OUT/frames.png (frames), $OUT/probe.md (what the landmarks place)," \
     "$OUT/experiment/report.md (the table), $OUT/experiment/train/iris/seed_0/final/ (contact sheet with landmarks, rollout videos)"
