#!/bin/bash
# The real datasets of issue 3, one after another; resumable: run it again to continue.
# Run from the repository root, in the background at low priority on a shared machine:
#   nohup nice -n 19 src/gcnet_training/scripts/generate_datasets.sh > data/gen.log 2>&1 &
# (the session of issue 3 ran this very script as data/generate_all.sh)
cd "$(dirname "$0")/../../.." || exit 1
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
for spec in "hover_nominal 20000" "waypoint_adaptive 10000" "hover_adaptive 20000"; do
  set -- $spec
  echo "=== $(date -u +%FT%TZ) start $1 $2"
  .venv/bin/gcnet-dataset generate --scenario "$1" --count "$2" --out "data/$1" --workers 2 --seed 0
  rc=$?
  echo "=== $(date -u +%FT%TZ) end $1 rc=$rc"
done
