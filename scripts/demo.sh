#!/usr/bin/env bash
# The end-to-end job on the shipped sample logs; `make demo` runs it with .venv/bin on PATH:
# errors of the walking log -> identification -> plan -> replay of the walking and push logs
# under the schedule, compared with the paper's low and high fixed gains -> demo_output/report.html.
set -euo pipefail
cd "$(dirname "$0")/.."
out=demo_output
mkdir -p "$out"
walk=sample_logs/walk-rough.mcap
push=sample_logs/push-ros2-mcap
ident=sample_logs/identify.mcap
for f in "$walk" "$push" "$ident"; do
    if [ ! -e "$f" ]; then
        echo "Error: $f is missing; regenerate the sample logs (see sample_logs/README.md)" >&2
        exit 2
    fi
done
bounds=0.04,0.04,0.04,0.5236,0.5236,0.5236   # the paper's b: 4 cm, pi/6 rad

echo "== impplan inspect $walk"
impplan inspect "$walk"

echo "== impplan errors $walk"
impplan errors "$walk" -o "$out/errors.json" --plot "$out/errors.png" --force

echo "== impplan identify $ident"
impplan identify "$ident" -o "$out/identified.json" --plot "$out/identify" --force

echo "== impplan plan: the paper's bounds and limits over the push log's inertia"
impplan plan --errors "$out/errors.json" --inertia-log "$push" --b "$bounds" \
    --identified "$out/identified.json" -o "$out/schedule.json" --plot "$out/schedule.png" --force

for log in "$walk" "$push"; do
    name=$(basename "$log" .mcap)
    echo "== impplan replay $log under the schedule, against the low and high fixed gains"
    impplan replay "$log" --schedule "$out/schedule.json" --identified "$out/identified.json" \
        --compare low --compare high --fail-on none -o "$out/replay-$name" --force
done
impplan report "$out/replay-walk-rough/summary.json" -o "$out/report.html" --force

echo
echo "Report: $out/report.html (the walking log under the schedule)"
echo "        $out/replay-push-ros2-mcap/report.html (a 170 N push and an obstacle: beyond the bounds' guarantee)"
echo "All outputs in $out/"
