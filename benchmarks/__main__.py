"""Run the benchmarks: ``python -m benchmarks [NAME ...]`` (``make bench``).

Each ``benchmarks/bench_<name>.py`` has a ``main() -> None`` that prints its figures.
Set ``IMPPLAN_BENCH_SCALE`` (default 1.0) to shrink or grow the generated inputs.
Everything runs with the memory setting the command line uses
(:func:`impplan_cli.memory.prefer_base_pages`), so baselines and commands compare alike.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import time

import benchmarks
from impplan_cli.memory import prefer_base_pages


def run(names: list[str]) -> None:
    """Run the named benchmarks, or all of them."""
    if prefer_base_pages():
        print("   transparent huge pages off (free page reporting; IMPPLAN_HUGEPAGES=1 keeps them)")
    found = sorted(
        m.name[len("bench_") :]
        for m in pkgutil.iter_modules(benchmarks.__path__)
        if m.name.startswith("bench_")
    )
    for name in names or found:
        if name not in found:
            sys.exit(f"Error: no benchmark {name!r}; known: {', '.join(found)}")
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        importlib.import_module(f"benchmarks.bench_{name}").main()
        print(f"   ({time.perf_counter() - start:.1f} s in all)", flush=True)


if __name__ == "__main__":
    run(sys.argv[1:])
