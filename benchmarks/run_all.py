"""Run every benchmark script in this folder, one after another, with its default settings.

Each script prints its own table and writes JSON (and sometimes a PNG) to
``benchmarks/results/``. Some take several minutes (the restitution frame-rate
study about ten); run a single script directly to repeat one measurement.

Usage: python benchmarks/run_all.py [NAME ...]   (names without .py; default: all)
"""

import subprocess
import sys
import time
from pathlib import Path


def main(names):
    here = Path(__file__).resolve().parent
    scripts = sorted(p for p in here.glob("*.py") if p.name != Path(__file__).name and not p.name.startswith("_"))
    if names:
        known = {p.stem: p for p in scripts}
        unknown = [n for n in names if n not in known]
        if unknown:
            sys.exit(f"unknown benchmark(s) {unknown}; available: {', '.join(sorted(known))}")
        scripts = [known[n] for n in names]
    failed = []
    for script in scripts:
        print(f"\n=== {script.stem} ===", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, str(script)], cwd=here.parent)
        print(f"=== {script.stem}: exit {rc}, {time.perf_counter() - t0:.0f} s ===", flush=True)
        if rc:
            failed.append(script.stem)
    if failed:
        sys.exit(f"failed: {', '.join(failed)}")


if __name__ == "__main__":
    main(sys.argv[1:])
