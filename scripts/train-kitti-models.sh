#!/usr/bin/env bash
# Trains the models of models/kitti/ (what `fvl predict` uses when no --model is given) for
# KITTI's colour camera 2: 1242 x 375, fx = fy = 721.5, 1.65 m above the road.
#
#   scripts/train-kitti-models.sh [OUT]   (default OUT: out/kitti-models; about 40 minutes on 2 cores
#                                          before CVAE-X joined, whose two trainings took 7 and 3.5 min
#                                          in bf16 on one thread; the script trains in fp32)
#
# 1. The built-in world rendered for that camera, true features only (no frames): 300 videos.
# 2. RNN-ED-X, -XE, -XO, -XOE, Conv1D and the sampling CVAE-X (hidden 128) on it, 20 epochs, two
#    trainings at a time. RNN-ED-X reads the box velocity too (--box-input position+velocity: the
#    choice of docs/RESULTS.md, "KITTI tracker output"); the others the boxes as in the paper.
# 3. RNN-ED-X and CVAE-X fine-tuned on the real KITTI tracking boxes (boxes only; KITTI's tracking set has
#    no odometry, so the E and O models stay simulator-only): the labels and, when there are
#    trackers' results in kitti-tracking/trackers/*/ (or TRACKS=DIR,DIR), theirs too, stride 1,
#    lr 0.0001, 15% held out, mirrored, and RNN-ED-X with detector-like jitter on half of its
#    windows' boxes (the recipe chosen on held-out training sequences, docs/RESULTS.md "KITTI
#    tracker output"); without them the labels alone (stride 2, lr 0.0005).
# 4. The future ego-motion predictor (fvl train --model ego with its defaults: hidden 64, 30 epochs,
#    stride 1) on the same drives' poses, as OUT/models/ego.pt. It is not shipped: on real KITTI
#    visual odometry it is worse than constant velocity (models/kitti/README.md).
# 5. Each best model written to OUT/models/<name>.pt (fvl checkpoint --convert: the model alone);
#    copy them to models/kitti/ to ship them.
#
# SEEDS="1 2 3" trains every model once per seed (OUT/runs/<model>-s<seed>; Table II over seeds);
# the shipped files are the first seed's. FVL overrides the binary; FVL_DATA_DIR is the data folder
# with kitti-tracking/ (label_02/, calib/; docs/DATA.md says what to download).
set -euo pipefail
cd "$(dirname "$0")/.."
FVL=${FVL:-build/fvl}
DATA=${FVL_DATA_DIR:-}
[[ -n $DATA ]] || { echo "train-kitti-models: set FVL_DATA_DIR to the folder with kitti-tracking/ (docs/DATA.md)" >&2; exit 2; }
OUT=${1:-out/kitti-models}
TRACKS=${TRACKS:-$(ls -d "$DATA"/kitti-tracking/trackers/*/ 2>/dev/null | sed 's#/$##' | paste -sd, -)}
SEEDS=${SEEDS:-1}
KITTI=$DATA/kitti-tracking
CALIB=$KITTI/calib/0000.txt
[[ -f $CALIB ]] || { echo "train-kitti-models: $CALIB not found (FVL_DATA_DIR; docs/DATA.md)" >&2; exit 2; }
mkdir -p "$OUT/runs" "$OUT/models" "$OUT/logs"

[[ -f $OUT/sim/store/store.json ]] ||
  $FVL --quiet simulate --camera "$CALIB" --no-render --videos 300 --seed 11 --train-fraction 1 --out "$OUT/sim" \
    > "$OUT/logs/simulate.log"

X_INPUT=(--box-input position+velocity)
train() {  # model seed [extra options]
  local m=$1 s=$2; shift 2
  [[ $m == x ]] && set -- "${X_INPUT[@]}" "$@"
  # Done before (a re-run after an interruption): its log ends with the best epoch.
  grep -qs "^best epoch" "$OUT/logs/$m-sim-s$s.log" && return 0
  $FVL --threads 1 --quiet train --data "$OUT/sim/store" --model "$m" --hidden 128 --epochs 20 --stride 2 \
    --seed "$s" --overwrite --out "$OUT/runs/$m-sim-s$s" "$@" > "$OUT/logs/$m-sim-s$s.log" 2>&1
}

# Two trainings at a time, one thread each: the fastest use of 2 cores (docs/METHODS.md, speed).
jobs_list=()
for s in $SEEDS; do for m in x xo xoe xe conv1d cvae-x; do jobs_list+=("$m $s"); done; done
for ((i = 0; i < ${#jobs_list[@]}; i += 2)); do
  train ${jobs_list[i]} &
  if ((i + 1 < ${#jobs_list[@]})); then train ${jobs_list[i + 1]} & fi
  wait
done

X_TUNE=()
if [[ -n $TRACKS ]]; then
  boxes=(--tracks "$KITTI/label_02,$TRACKS" --stride 1 --val-fraction 0.15 --lr 0.0001 --flip)
  X_TUNE=(--jitter 0.013 --jitter-size 0.016 --jitter-outliers 0.05 --jitter-share 0.5)
else
  boxes=(--stride 2 --val-fraction 0.05)
fi
for s in $SEEDS; do
  $FVL --threads 2 --quiet train --data "$KITTI" --model x --hidden 128 --epochs 20 "${boxes[@]}" "${X_INPUT[@]}" "${X_TUNE[@]}" \
    --seed "$s" --init "$OUT/runs/x-sim-s$s" --overwrite --out "$OUT/runs/x-kitti-s$s" > "$OUT/logs/x-kitti-s$s.log" 2>&1
  # The sampling CVAE-X alike; its run ends by choosing the spread of its futures on the held-out videos.
  $FVL --threads 2 --quiet train --data "$KITTI" --model cvae-x --hidden 128 --epochs 20 "${boxes[@]}" \
    --seed "$s" --init "$OUT/runs/cvae-x-sim-s$s" --overwrite --out "$OUT/runs/cvae-x-kitti-s$s" \
    > "$OUT/logs/cvae-x-kitti-s$s.log" 2>&1
done

# The future ego-motion predictor (fvl predict's E without a planner) on the same drives' poses.
for s in $SEEDS; do
  grep -qs "^best epoch" "$OUT/logs/ego-sim-s$s.log" ||
    $FVL --threads 2 --quiet train --data "$OUT/sim/store" --model ego \
      --seed "$s" --overwrite --out "$OUT/runs/ego-sim-s$s" > "$OUT/logs/ego-sim-s$s.log" 2>&1
done

s=${SEEDS%% *}
cp "$OUT/runs/ego-sim-s$s/best.pt" "$OUT/models/ego.pt"  # already the model alone (no training state)
for pair in "rnn-ed-x x-kitti" "rnn-ed-xe xe-sim" "rnn-ed-xo xo-sim" "rnn-ed-xoe xoe-sim" "conv1d conv1d-sim" \
  "cvae-x cvae-x-kitti"; do
  set -- $pair
  $FVL checkpoint "$OUT/runs/$2-s$s" --convert "$OUT/models/$1.pt" > /dev/null
done
ls -l "$OUT/models"
