"""Issue 7's check on real simulator runs: a run against itself gives zero distances, a run with
another seed stays within the bootstrap null level, a run with a different e_t goes beyond it.

Slow on a fresh checkout (the simulator's kernels compile, tens of seconds); run with -m slow.
"""

import numpy as np
import pandas as pd
import pytest

from compare.camera import ChamberCamera
from compare.geometry import MillGeometry
from compare.motion import compare_motion
from compare.observe import observe_trajectories

pytestmark = pytest.mark.slow

SCENE = {
    "scene": {"type": "mill", "duration_s": 0.3, "seed": 1},
    "balls": {"count": 400, "radius_m": 0.0025, "density_kg_m3": 7800.0, "speed_mps": 2.0},
    "drum": {"radius_m": 0.065, "length_m": 0.15},
    "gravity": {"g_mps2": 9.81},
    "contact": {"ball_ball": {"e_n": 0.95, "e_t": 1.0}},
    "output": {"frame_interval_s": 0.002},
}
GEOM = MillGeometry(drum_radius_m=0.065, drum_length_m=0.15)  # this scene has no rotor
CAM = ChamberCamera(px_per_m=3000.0, cx_px=250.0, cy_px=240.0, wall_x_m=GEOM.wall_x_m, width_px=500, height_px=480)


@pytest.fixture(scope="module")
def seen(tmp_path_factory):
    simulator = pytest.importorskip("simulator")
    base = tmp_path_factory.mktemp("runs")
    out = {}
    for name, overrides in (("a", {}), ("a_seed2", {"scene.seed": 2}), ("b_et0", {"contact.ball_ball.e_t": 0.0})):
        simulator.simulate(SCENE, base / name, overrides=overrides, progress=False)
        traj = pd.read_parquet(base / name / "trajectories.parquet")
        out[name] = observe_trajectories(traj, CAM, GEOM, 0.0025, depth_m=0.03)
    return out


def test_self_other_seed_and_other_e_t(seen):
    same = compare_motion(seen["a"], seen["a"], CAM, 0.065, n_boot=300)
    seed = compare_motion(seen["a"], seen["a_seed2"], CAM, 0.065, n_boot=300)
    et = compare_motion(seen["a"], seen["b_et0"], CAM, 0.065, n_boot=300)
    for name in ("wasserstein", "ks", "js"):
        assert same["speed"][name]["value"] == 0.0
        assert not seed["speed"][name]["significant"], seed["speed"][name]
        assert et["speed"][name]["significant"], et["speed"][name]
        assert et["speed"][name]["value"] > et["speed"][name]["null_high"] > 0
    assert same["occupancy"]["js"] == 0.0
    assert same["impacts"]["n_simulated"] > 20 and same["impacts"]["wasserstein"]["value"] == 0.0
    # rough balls (e_t = 0) turn translation into spin: slower in the camera's view
    assert et["speed"]["median_tracked_mps"] < 0.8 * et["speed"]["median_simulated_mps"]
    assert np.isfinite(seed["speed"]["wasserstein"]["value"])
