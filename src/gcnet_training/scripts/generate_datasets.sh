#!/bin/bash
# Every dataset behind the shipped networks (issue 3), in the order they were made; resumable:
# run it again and each command continues its dataset (finished ones return at once).
# From the repository root, in the background:
#   nohup nice -n 19 src/gcnet_training/scripts/generate_datasets.sh > data/gen.log 2>&1 &
# Counts are what the shipped models used; the full-box datasets are declared at 20,000 so
# that they can keep growing (a later shard is held out from a model trained before it).
# The on-policy datasets need the first-round model (see the model cards for the trainings).
cd "$(dirname "$0")/../../.." || exit 1
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
G=".venv/bin/gcnet-dataset"
run() { echo "=== $(date -u +%FT%TZ) $*"; "$G" "$@"; echo "=== $(date -u +%FT%TZ) rc=$?"; }

# nominal hover: full box (seeds 0 and 1), near the target, hover-to-hover starts
run generate --scenario hover_nominal --count 20000 --out runs/data/hover_nominal --workers 2 --seed 1
run generate --scenario hover_nominal --count 20000 --out data/hover_nominal --workers 2 --seed 0
run generate --scenario hover_nominal --region near --count 3000 --shard-size 250 --out data/hover_nominal_near --workers 2 --seed 0
run generate --scenario hover_nominal --region rest --count 2000 --shard-size 250 --out data/hover_nominal_rest --workers 2 --seed 0
# adaptive hover: full box (seed 0 was made with walk settings of an earlier code version;
# seed 2 with the current ones), near, rest
run generate --scenario hover_adaptive --count 20000 --out data/hover_adaptive --workers 2 --seed 2
run generate --scenario hover_adaptive --region near --count 4000 --shard-size 250 --out data/hover_adaptive_near --workers 2 --seed 0
run generate --scenario hover_adaptive --region rest --count 3000 --shard-size 250 --out data/hover_adaptive_rest --workers 2 --seed 0
# adaptive waypoint pass, target vx >= min_vx (scenarios.yaml): full box (the paper's 10,000),
# held out (seed 9), and a full box of short walks (20 per shard: 20 times the independent starts)
run generate --scenario waypoint_adaptive --count 10000 --out data/waypoint_adaptive_vx1 --workers 2 --seed 1
run generate --scenario waypoint_adaptive --count 500 --out data/waypoint_adaptive_vx1_heldout --workers 2 --seed 9
run generate --scenario waypoint_adaptive --count 20000 --shard-size 20 --out data/waypoint_adaptive_vx1_s20 --workers 2 --seed 3
# on-policy rounds (states visited by the first-round networks: runs/v2/*); the adaptive one
# was stopped after 2,250 of its 4,000 trajectories (its solves take 23 IPOPT iterations)
run onpolicy --model runs/v2/hover_nominal/hover_nominal.onnx --from runs/data/hover_nominal --flights 3000 --per-flight 2 --out data/hover_nominal_onpolicy1 --workers 2 --seed 11 --shard-size 250
run onpolicy --model runs/v2/hover_adaptive/hover_adaptive.onnx --from runs/data/hover_adaptive --flights 2000 --per-flight 2 --out data/hover_adaptive_onpolicy1 --workers 2 --seed 11 --shard-size 250
# second adaptive round (states visited by runs/v3/hover_adaptive)
run onpolicy --model runs/v3/hover_adaptive/hover_adaptive.onnx --from runs/data/hover_adaptive --flights 750 --per-flight 2 --out data/hover_adaptive_onpolicy2 --workers 2 --seed 12 --shard-size 250
# third adaptive round: flights of runs/v4/hover_adaptive from independent uniform draws of the box
run onpolicy --model runs/v4/hover_adaptive/hover_adaptive.onnx --from runs/data/hover_adaptive --start box --flights 1500 --per-flight 1 --out data/hover_adaptive_onpolicy3 --workers 2 --seed 13 --shard-size 250
# waypoint: flights of runs/v5/waypoint_adaptive (trained on data/waypoint_adaptive_vx1) from box draws
run onpolicy --model runs/v5/waypoint_adaptive/waypoint_adaptive.onnx --from data/waypoint_adaptive_vx1 --start box --flights 1500 --per-flight 1 --out data/waypoint_adaptive_vx1_onpolicy1 --workers 2 --seed 23 --shard-size 250
run onpolicy --model runs/v5/waypoint_adaptive/waypoint_adaptive.onnx --from data/waypoint_adaptive_vx1 --start box --flights 1500 --per-flight 1 --out data/waypoint_adaptive_vx1_onpolicy2 --workers 2 --seed 24 --shard-size 100
# a third box-start set from runs/v7's flights (stopped after 1,700: 1,695 converged)
run onpolicy --model runs/v7/waypoint_adaptive/waypoint_adaptive.onnx --from data/waypoint_adaptive_vx1 --start box --flights 1500 --per-flight 1 --out data/waypoint_adaptive_vx1_onpolicy3 --workers 2 --seed 25 --shard-size 100
# failures: box draws whose flights fail, and 2 states each of those flights visit; of runs/v7
# (the second stopped after 1,600 of 4,500) and of runs/v9/snap (round 4; see the model card)
run onpolicy --model runs/v7/waypoint_adaptive/waypoint_adaptive.onnx --from data/waypoint_adaptive_vx1 --start failures --candidates 24000 --flights 1200 --per-flight 2 --out data/waypoint_adaptive_vx1_failures1 --workers 2 --seed 26 --shard-size 100
run onpolicy --model runs/v7/waypoint_adaptive/waypoint_adaptive.onnx --from data/waypoint_adaptive_vx1 --start failures --candidates 24000 --flights 1500 --per-flight 2 --out data/waypoint_adaptive_vx1_failures2 --workers 2 --seed 27 --shard-size 100
run onpolicy --model runs/v9/snap/wp.onnx --from data/waypoint_adaptive_vx1 --start failures --candidates 48000 --flights 1500 --per-flight 2 --out data/waypoint_adaptive_vx1_failures3 --workers 2 --seed 28 --shard-size 100
