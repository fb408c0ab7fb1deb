"""Issue 10/11's cloth-through-cloth probe: the fling test's tiny top (tests/test_sim.py: tops
seed 1, sleeves 0.4 m, sim=cpu with a 96-pixel camera), random_deform(2, seed=0), a shoulder
fling, 40 free frames; after each, the mesh's self-intersections (all: edges through a triangle
they share no vertex with; far: more than two mesh rings apart, metrics.self_intersections),
the highest point and the coverage.

    .venv/bin/python tools/self_intersection_probe.py [KEY=VALUE ...]
    .venv/bin/python tools/self_intersection_probe.py cloth.self_friction_load=3
KEY=VALUE: sim overrides."""

import sys

from omegaconf import OmegaConf

from ugm import conf
from ugm.garments import make_garment
from ugm.sim import metrics
from ugm.sim.config import SimConfig
from ugm.sim.sim import GarmentSim

cfg = conf.compose(
    "train", ["sim=cpu", "sim.camera.resolution=96", *(f"sim.{kv}" for kv in sys.argv[1:])]
)
top = make_garment("tops", seed=1, resolution="tiny", sleeve_length=0.4)
sim = GarmentSim([top], config=SimConfig.from_dict(OmegaConf.to_container(cfg.sim, resolve=True)))


def report(stage: str) -> None:
    q = sim.positions()[0]
    every = metrics.self_intersections(top, q, rings=0)
    far = metrics.self_intersections(top, q)
    print(
        f"{' '.join(sys.argv[1:]) or 'sim=cpu'} {stage}: intersections {every} (far {far}), "
        f"highest {q[:, 2].max():.3f} m, coverage {metrics.coverage(q, top):.3f}",
        flush=True,
    )


sim.random_deform(2, seed=0)
report("crumpled")
q = sim.positions()[0]
sim.fling(q[[top.keypoints["left_shoulder"], top.keypoints["right_shoulder"]]][None])
report("flung")
sim.step(40)
report("+40 frames")
