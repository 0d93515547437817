#!/usr/bin/env bash
# The end-to-end job on the shipped sample logs; `make demo` runs it with .venv/bin on PATH.
# Each step's output lands in demo_output/; the chain grows as commands are added.
set -euo pipefail
cd "$(dirname "$0")/.."
out=demo_output
mkdir -p "$out"
walk=sample_logs/walk-rough.mcap
if [ ! -e "$walk" ]; then
    echo "Error: $walk is missing; regenerate the sample logs (see sample_logs/README.md)" >&2
    exit 2
fi
has() { impplan "$1" --help >/dev/null 2>&1; }

echo "== impplan inspect $walk"
impplan inspect "$walk"

echo "== impplan errors $walk"
impplan errors "$walk" --plot "$out/errors.png" --force
impplan errors "$walk" --json > "$out/errors.json.part"
mv "$out/errors.json.part" "$out/errors.json"

ident=$(ls -d sample_logs/identify* 2>/dev/null | head -n 1 || true)
identified=()
if has identify && [ -n "$ident" ]; then
    echo "== impplan identify $ident"
    impplan identify "$ident" -o "$out/identified.json" --plot "$out/identify" --force
    identified=(--identified "$out/identified.json")
fi

if has plan; then
    echo "== impplan plan (paper's bounds and limits)"
    impplan plan --errors "$out/errors.json" --inertia 30,30,30,1.2,2.5,2.8 \
        --b 0.04,0.04,0.04,0.5236,0.5236,0.5236 --duration 10 "${identified[@]}" \
        -o "$out/schedule.json" --plot "$out/schedule.png" --force
fi

echo
echo "Outputs written to $out/: $(ls "$out" | tr '\n' ' ')"
