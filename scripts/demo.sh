#!/usr/bin/env bash
# The end-to-end job on the shipped sample logs; `make demo` runs it with .venv/bin on PATH:
# errors of the walking log -> identification -> plan (constant gains over the push log, and
# time-varying gains over the crawling log, whose inertia and bounds change, as the paper's
# Fig. 4 and 7) -> replays under the schedules, compared with the paper's low and high fixed gains
# -> demo_output/report.html, the whole chain on one page.
set -euo pipefail
cd "$(dirname "$0")/.."
out=demo_output
mkdir -p "$out"
walk=sample_logs/walk-rough.mcap
push=sample_logs/push-ros2-mcap
ident=sample_logs/identify.mcap
crawl=sample_logs/crawl.bag
for f in "$walk" "$push" "$ident" "$crawl"; do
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

# Crawling under a table: the inertia changes from walking to crawling (3 s to 6 s), and from 6 s
# the z bound is tightened to 12 mm to keep clear of the table top.
cat > "$out/bounds-crawl.yaml" <<'YAML'
- {t: 0.0, b: [0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236]}
- {t: 6.0, b: [0.04, 0.04, 0.012, 0.5236, 0.5236, 0.5236]}
YAML
echo "== impplan plan: time-varying gains over the crawling log's inertia and a bounds table"
impplan plan --errors "$out/errors.json" --inertia-log "$crawl" --bounds "$out/bounds-crawl.yaml" \
    --identified "$out/identified.json" -o "$out/schedule-crawl.json" \
    --plot "$out/schedule-crawl.png" --force
echo "== impplan replay $crawl under the time-varying schedule"
impplan replay "$crawl" --schedule "$out/schedule-crawl.json" --identified "$out/identified.json" \
    --compare low --compare high --fail-on none -o "$out/replay-crawl" --force

echo "== impplan report: the whole chain on one page"
impplan report --errors "$out/errors.json" --identified "$out/identified.json" \
    --schedule "$out/schedule.json" --schedule "$out/schedule-crawl.json" \
    --replay "$out/replay-walk-rough" --replay "$out/replay-push-ros2-mcap" \
    --replay "$out/replay-crawl" -o "$out/report.html" --force

echo
echo "Report: $out/report.html: the errors found and where, the identified masses and intrinsic"
echo "        damping with their 95 % intervals, both schedules (constant, and time-varying over the"
echo "        crawling log) and the verdict of each replay: the walking log and the crawl pass; the"
echo "        push log fails (a 170 N push and an obstacle: beyond the bounds' guarantee)"
echo "        Each replay's own page: $out/replay-*/report.html"
echo "All outputs in $out/"
