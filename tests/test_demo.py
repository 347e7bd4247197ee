"""``ballmill demo``: the whole chain runs and says where its products are."""

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd


def test_demo_runs_the_chain_and_prints_where_everything_went(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "ballmill", "demo", "--out", str(out), "--balls", "40",
         "--duration-s", "0.05", "--quiet"],
        capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    printed = dict(
        line.split(None, 1) for line in proc.stdout.splitlines()[1:] if line.startswith("  ")
    )
    for name in ("report", "recording", "curve", "impacts", "metrics"):
        assert Path(printed[name].strip()).is_file(), name
    # the fitted curve comes from the rendered drop tests: a viscoelastic law near e = 0.9
    curve = json.loads((out / "restitution" / "curve.json").read_text())
    assert curve["schema"] == "ballmill.curve/1" and curve["quantity"] == "e_n"
    impacts = pd.read_csv(out / "restitution" / "impacts.csv")
    assert len(impacts) >= 4 and impacts["e_n"].between(0.85, 0.97).all()
    # the simulation used that curve file, and the comparison read both sides
    scene = json.loads((out / "run_simulation" / "scene.json").read_text())
    assert "curve" in json.dumps(scene)
    metrics = json.loads((out / "comparison" / "metrics.json").read_text())
    assert metrics
    assert "rerun" in proc.stdout
    # nothing half-written is left beside the output
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]


def test_demo_refuses_a_non_empty_folder(tmp_path):
    (tmp_path / "keep.txt").write_text("mine")
    proc = subprocess.run(
        [sys.executable, "-m", "ballmill", "demo", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--force" in proc.stderr
    assert (tmp_path / "keep.txt").read_text() == "mine"
