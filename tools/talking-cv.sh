#!/bin/bash
# Cross-validation on the talking face's training half (frames 0-99) only,
# so build and tracking settings can be chosen without frames 100-199: four
# folds, each builds from ten frames of one half (every 5th, two offsets) and
# tracks the other half in order from automatic initialisation.
# Usage: tools/talking-cv.sh BUILD DATA_DIR/talking_face [aam-eval talking options...]
# Prints each fold's modes, mean and worst frame, then the mean over folds.
set -euo pipefail
build=$1; data=$2; shift 2
folds=("0,5,10,15,20,25,30,35,40,45:50-99" "50,55,60,65,70,75,80,85,90,95:0-49"
       "2,7,12,17,22,27,32,37,42,47:50-99" "52,57,62,67,72,77,82,87,92,97:0-49")
sum=0
for f in "${folds[@]}"; do
  train=${f%%:*}; frames=${f##*:}
  out=$("$build/tools/aam-eval" talking --data "$data" --train "$train" --frames "$frames" "$@")
  modes=$(sed -nE 's/.*levels, ([0-9]+) shape.*/\1/p' <<<"$out")
  mean=$(sed -nE 's/.*point error.*mean ([0-9.]+),.*/\1/p' <<<"$out")
  worst=$(sed -nE 's/.*point error.*max ([0-9.]+);.*/\1/p' <<<"$out")
  lost=$(sed -nE 's/.*losses \(no tracked object\) ([0-9]+).*/\1/p' <<<"$out")
  echo "  train ${train%%,*},...: tracks $frames: $modes shape modes, mean $mean px, worst $worst px, lost $lost"
  sum=$(python3 -c "print($sum + $mean)")
done
python3 -c "print(f'mean over the 4 folds: {$sum / 4:.3f} px')"
