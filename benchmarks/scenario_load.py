"""Time of `scenario.load` on scenarios/hexagon_fault.yaml: the first call in a process (the registries scanned,
the models built) and the median of the next ones, after `import qsmc.scenario` (timed apart).

    python benchmarks/scenario_load.py            # this tree
    PYTHONPATH=/path/to/other/tree python benchmarks/scenario_load.py   # another tree, same interpreter
"""

import statistics
import sys
import time
from pathlib import Path

t0 = time.perf_counter()
from qsmc import scenario  # noqa: E402

t_import = time.perf_counter() - t0
path = Path(__file__).resolve().parent.parent / "scenarios" / "hexagon_fault.yaml"
t0 = time.perf_counter()
scenario.load(path)
first = time.perf_counter() - t0
times = []
for _ in range(int(sys.argv[1]) if sys.argv[1:] else 50):
    t0 = time.perf_counter()
    scenario.load(path)
    times.append(time.perf_counter() - t0)
print(f"{scenario.__file__}: import {t_import * 1e3:.1f} ms, first load {first * 1e3:.2f} ms, "
      f"then median {statistics.median(times) * 1e3:.2f} ms (min {min(times) * 1e3:.2f}) over {len(times)}")
