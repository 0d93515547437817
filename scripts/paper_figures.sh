#!/usr/bin/env bash
# Regenerate figures in the style of the paper's Fig. 4 (crawling), Fig. 5 (bounds changed in
# simulation) and Fig. 7 (bounds changed while walking on rough terrain, with the identified
# intrinsic damping) from `impplan simulate` logs. Usage: paper_figures.sh [OUTDIR]
# PAPER_DURATION (s) shortens the logs (the tests use it); the defaults are the scenarios'.
set -euo pipefail
out=${1:-docs/figures}
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
dur=()
if [ -n "${PAPER_DURATION:-}" ]; then dur=(--duration "$PAPER_DURATION"); fi

# The paper's simulation values (Sec. IV) and its experiment's (Sec. V).
sim_x0=0.0218,0.0160,0.0057,0.0192,0.0097,0.0301
sim_xd0=0.1729,0.1240,0.0635,0.4331,0.2396,0.1633
exp_x0=0.0337,0.0360,0.0193,0.0231,0.0279,0.0211
exp_xd0=0.2157,0.1812,0.1264,0.2712,0.2447,0.1409
b_fig4=0.04,0.04,0.04,0.5236,0.5236,0.5236

echo "== Fig. 4: walking, transition and crawling under a table"
impplan simulate crawl -o "$tmp/crawl.mcap" "${dur[@]}" > /dev/null
impplan plan --x0-max "$sim_x0" --xdot0-max "$sim_xd0" --inertia-log "$tmp/crawl.mcap" \
    --b "$b_fig4" -o "$tmp/crawl.json" --plot "$out/fig4_crawl_schedule.png" --force > /dev/null
impplan replay "$tmp/crawl.mcap" --schedule "$tmp/crawl.json" --fail-on none \
    -o "$tmp/crawl-replay" > /dev/null
cp "$tmp/crawl-replay/replay_x.png" "$out/fig4_crawl_replay_x.png"

echo "== Fig. 5: the user tightens and relaxes the bounds (simulation)"
printf 'bound-change:\n  schedule: fig5\n' > "$tmp/fig5.yaml"
impplan simulate bound-change --config "$tmp/fig5.yaml" -o "$tmp/fig5.mcap" "${dur[@]}" > /dev/null
impplan plan --x0-max "$sim_x0" --xdot0-max "$sim_xd0" --inertia-log "$tmp/fig5.mcap" \
    --bounds "$tmp/fig5.mcap" -o "$tmp/fig5.json" --plot "$out/fig5_bound_change.png" --force > /dev/null

echo "== Fig. 7: rough terrain, bounds tightened and reset, intrinsic damping subtracted"
impplan simulate bound-change -o "$tmp/fig7.mcap" "${dur[@]}" > /dev/null
impplan simulate identify -o "$tmp/identify.mcap" > /dev/null
impplan identify "$tmp/identify.mcap" -o "$tmp/identified.json" > /dev/null
impplan plan --x0-max "$exp_x0" --xdot0-max "$exp_xd0" --inertia-log "$tmp/fig7.mcap" \
    --bounds "$tmp/fig7.mcap" --identified "$tmp/identified.json" -o "$tmp/fig7.json" \
    --plot "$out/fig7_rough_terrain.png" --force > /dev/null
impplan replay "$tmp/fig7.mcap" --schedule "$tmp/fig7.json" --identified "$tmp/identified.json" \
    --fail-on none -o "$tmp/fig7-replay" > /dev/null
cp "$tmp/fig7-replay/replay_x.png" "$out/fig7_rough_terrain_replay_x.png"

echo "== Replay verdicts: a push and an obstacle under a plan for walking (docs/replay.md)"
impplan simulate push -o "$tmp/push.mcap" "${dur[@]}" > /dev/null
impplan plan --x0-max "$sim_x0" --xdot0-max "$sim_xd0" --inertia-log "$tmp/push.mcap" \
    --b "$b_fig4" -o "$tmp/push.json" --force > /dev/null
impplan replay "$tmp/push.mcap" --schedule "$tmp/push.json" --compare low --compare high \
    --fail-on none -o "$tmp/push-replay" > /dev/null
cp "$tmp/push-replay/replay_z.png" "$out/replay_push_z.png"
echo "figures written to $out/"
