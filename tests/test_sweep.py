"""Parameter sweeps on Dask: validation, caching, equality with serial runs, external scheduler."""

import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from simulator import simulate
from simulator.sweep import load_sweep, sweep

BOX = """
[scene]
type = "box"
duration_s = 0.03
seed = 1

[balls]
count = 120
radius_m = 0.0025
density_kg_m3 = 7800.0
speed_mps = 1.0

[box]
packing_fraction = 0.1
periodic = true

[gravity]
g_mps2 = 0.0

[contact.ball_ball]
e_n = 1.0
e_t = 1.0
"""

# The smallest sweep file of design.md, exactly as written there.
SWEEP = """[sweep]
base = "box.toml"
seeds = [1, 2]

[sweep.grid]
"contact.ball_ball.e_n" = [0.8, 0.9]
"""

_DETERMINISTIC = ("collisions", "events_processed", "energy", "max_overlap_m", "sim_time_s")


def _write(tmp_path, sweep_text=SWEEP, box_text=BOX):
    (tmp_path / "box.toml").write_text(box_text)
    (tmp_path / "sweep.toml").write_text(sweep_text)
    return tmp_path / "sweep.toml"


def _summary(run_dir):
    s = json.loads((Path(run_dir) / "summary.json").read_text())
    return {k: s[k] for k in _DETERMINISTIC if k in s}


def test_design_sweep_on_two_workers_equals_serial_runs_and_resumes(tmp_path):
    sw_file = _write(tmp_path)
    out = tmp_path / "out"
    table = sweep(sw_file, out, n_workers=2, progress=False)
    assert len(table) == 4
    assert set(table["status"]) == {"ok"}
    assert sorted(zip(table["contact.ball_ball.e_n"], table["seed"])) == [
        (0.8, 1), (0.8, 2), (0.9, 1), (0.9, 2)
    ]
    assert pd.read_parquet(out / "results.parquet").shape[0] == 4
    # headline quantities: inelastic runs dissipate, impact quantiles are ordered
    assert (table["power_dissipated_W"] > 0).all()
    assert (table["v_impact_ball_ball_q50_mps"] <= table["v_impact_ball_ball_q90_mps"]).all()
    assert (table["rate_ball_ball_per_s"] > 0).all()

    # the same runs one by one, without Dask, give identical results
    for row in table.itertuples():
        ov = {"contact.ball_ball.e_n": getattr(row, "_1"), "scene.seed": row.seed}
        serial = tmp_path / f"serial_{row.key}"
        simulate(str(tmp_path / "box.toml"), serial, overrides=ov, progress=False)
        assert _summary(serial) == _summary(out / "runs" / row.key)

    # different e_n really gives different runs (the comparison above can fail)
    keys = table.set_index(["contact.ball_ball.e_n", "seed"])["key"]
    assert _summary(out / "runs" / keys[(0.8, 1)]) != _summary(out / "runs" / keys[(0.9, 1)])

    # an interrupted sweep: two run folders missing, a half-written temp folder left behind
    for key in table["key"][:2]:
        shutil.rmtree(out / "runs" / key)
    (out / "runs" / f".{table['key'][0]}.dead.tmp").mkdir()
    again = sweep(sw_file, out, n_workers=2, progress=False)
    status = dict(zip(again["key"], again["status"]))
    assert [status[k] for k in table["key"]] == ["ok", "ok", "cached", "cached"]
    for key in table["key"]:
        assert (out / "runs" / key / "summary.json").is_file()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sweep_against_a_separately_started_scheduler(tmp_path):
    sw_file = _write(tmp_path, SWEEP.replace("seeds = [1, 2]", "seeds = [3]"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    bindir = Path(sys.executable).parent
    sched = subprocess.Popen(
        [str(bindir / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
         "--dashboard-address", ":0", "--no-show"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    worker = subprocess.Popen(
        [str(bindir / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
         "--no-dashboard"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path,
    )
    try:
        from distributed import Client

        deadline = time.time() + 60
        while True:
            try:
                with Client(address, timeout=5) as c:
                    if c.scheduler_info()["workers"]:
                        break
            except OSError:
                pass
            assert time.time() < deadline, "the Dask scheduler and worker did not come up"
            time.sleep(0.5)
        table = sweep(sw_file, tmp_path / "out", scheduler=address, progress=False)
        assert list(table["status"]) == ["ok", "ok"]
        assert table["events_processed"].gt(0).all()
    finally:
        for p in (worker, sched):
            p.terminate()
        for p in (worker, sched):
            p.wait(timeout=30)


@pytest.mark.parametrize(
    "sweep_text, message",
    [
        (SWEEP + 'colour = "red"\n', "sweep.grid.colour"),
        (SWEEP.replace('"contact.ball_ball.e_n" = [0.8, 0.9]', '"balls.colour" = [1, 2]'), "colour"),
        (SWEEP.replace('"contact.ball_ball.e_n" = [0.8, 0.9]', ""), "sweep.grid"),
        (SWEEP.replace("[0.8, 0.9]", "[]"), "contact.ball_ball.e_n"),
        (SWEEP.replace("[0.8, 0.9]", "[0.8, 1.7]"), "e_n"),
        (SWEEP.replace("seeds = [1, 2]", "seeds = []"), "sweep.seeds"),
        (SWEEP.replace("[sweep]", "[sweep]\nreplicas = 3"), "sweep.replicas"),
    ],
)
def test_bad_sweep_is_refused_before_any_run(tmp_path, sweep_text, message):
    sw_file = _write(tmp_path, sweep_text)
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        sweep(sw_file, out, n_workers=1, progress=False)
    assert not out.exists()


def test_run_keys_depend_on_scene_seed_and_curve_contents(tmp_path):
    curve = {
        "schema": "ballmill.curve/1", "quantity": "e_n", "pair": "ball-ball", "model": "constant",
        "params": {"value": 0.85}, "v_range_mps": [0.0, 100.0],
    }
    (tmp_path / "c.json").write_text(json.dumps(curve))
    box = BOX.replace("e_n = 1.0", 'e_n = { curve = "c.json" }')
    sw_file = _write(tmp_path, SWEEP.replace('"contact.ball_ball.e_n" = [0.8, 0.9]', '"balls.speed_mps" = [1.0]'), box)
    keys1 = [r.key for r in load_sweep(sw_file).runs]
    assert len(set(keys1)) == 2  # two seeds, two keys
    assert [r.key for r in load_sweep(sw_file).runs] == keys1  # stable
    curve["params"]["value"] = 0.86
    (tmp_path / "c.json").write_text(json.dumps(curve))
    keys2 = [r.key for r in load_sweep(sw_file).runs]
    assert set(keys1).isdisjoint(keys2)
