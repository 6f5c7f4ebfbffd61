#!/usr/bin/env bash
# The chapter's H-infinity, LQR and flatness controllers and the two classic trackers of
# examples/ (Kanayama, pure pursuit) on the MuJoCo robot, on the circle, the eight and the
# waypoints path, each started 0.3 m, -0.3 m, 0.2 rad off the reference: one table and
# one figure per path (docs/comparison.md). Run from the repository root:
#   bash examples/side_by_side.sh [OUT]        (default OUT: runs/side_by_side)
set -euo pipefail
out=${1:-runs/side_by_side}
export PYTHONPATH="examples${PYTHONPATH:+:$PYTHONPATH}"
# The shipped unicycle_waypoints path (0.8 m/s); circle and eight at 1 m/s, size 2 m.
waypoints='[[0, 0], [4, 1], [8, 4], [10, 9], [7, 13], [2, 14], [-2, 11]]'
for path in circle eight waypoints; do
  if [ "$path" = waypoints ]; then
    ref=(--set reference.path=waypoints --set "reference.waypoints=$waypoints" --set reference.speed=0.8)
  else
    ref=(--set "reference.path=$path")
  fi
  for kind in hinf lqr flatness; do
    unimoto run unicycle_circle "${ref[@]}" --set "controller.kind=$kind" \
      --set "name=${path}_$kind" --out "$out" > /dev/null
  done
  for law in kanayama pure_pursuit; do
    unimoto run "examples/unicycle_circle_$law.yaml" "${ref[@]}" \
      --set "name=${path}_$law" --out "$out" > /dev/null
  done
  unimoto compare "$out/${path}"_{hinf,lqr,flatness,kanayama,pure_pursuit}.json \
    --labels hinf,lqr,flatness,kanayama,pure_pursuit --metrics rmse,late_rmse,max_abs_error \
    --png "$out/$path.png" --markdown
done
