#!/usr/bin/env bash
# The end-to-end job on the shipped sample logs; `make demo` runs it inside .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
out=demo_output
mkdir -p "$out"
log=sample_logs/walk-rough.mcap
impplan inspect "$log"
impplan errors "$log" --plot "$out/errors.png" --force
impplan errors "$log" --json > "$out/errors.json"
echo "Report written to $out/"
