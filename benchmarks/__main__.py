"""Run the benchmarks: ``python -m benchmarks [NAME ...]`` (``make bench``).

Each ``benchmarks/bench_<name>.py`` has a ``main() -> None`` that prints its figures.
Set ``IMPPLAN_BENCH_SCALE`` (default 1.0) to shrink or grow the generated inputs.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import time

import benchmarks


def run(names: list[str]) -> None:
    """Run the named benchmarks, or all of them."""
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
