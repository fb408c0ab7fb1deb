"""Times ``GarmentSim`` builds (two unless BUILDS) of N default tops (issue 10; docs/benchmarks.md).

Usage: ``python tools/sim_build_time.py N [DEVICE [BUILDS]]``, e.g. ``... 64 cpu 2``.
"""

import sys
import time

from ugm.garments import make_garment
from ugm.sim.bench import sim_config
from ugm.sim.sim import GarmentSim

count = int(sys.argv[1])
device = sys.argv[2] if len(sys.argv) > 2 else "cpu"
garments = [make_garment("tops", seed=seed) for seed in range(count)]
config = sim_config("default", [], device=device)
for _ in range(int(sys.argv[3]) if len(sys.argv) > 3 else 2):
    start = time.perf_counter()
    GarmentSim(garments, config=config)
    print(f"GarmentSim of {count} default tops built in {time.perf_counter() - start:.1f} s")
