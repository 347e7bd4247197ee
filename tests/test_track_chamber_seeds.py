"""The many-seeds chamber benchmark (benchmarks/track_chamber_seeds.py): seed lists and the bars."""

import pytest


def test_seed_lists_and_bad_ones(load_benchmark):
    mod = load_benchmark("track_chamber_seeds")
    assert mod.parse_seeds("101-104,7") == [101, 102, 103, 104, 7]
    assert mod.parse_seeds("53") == [53]
    for bad in ("104-101", "a-b", "1,,2", "7.5"):
        with pytest.raises(SystemExit, match="--seeds"):
            mod.parse_seeds(bad)


def test_a_row_meets_a_bar_only_on_its_side(load_benchmark):
    mod = load_benchmark("track_chamber_seeds")
    row = {"recall": 0.97, "precision": 0.9799, "rms_px": 0.3, "id_switches_per_100": 0.49}
    assert mod.meets(row) == {"recall": True, "precision": False, "rms_px": False, "id_switches_per_100": True}


def _tiny_run(folder, frames=3):
    """A run folder as the simulator writes it: two balls in a drum with a rotor, ``frames`` frames."""
    import json

    import pandas as pd

    folder.mkdir()
    scene = {"scene": {"type": "mill", "seed": 3}, "balls": {"count": 2, "radius_m": 0.004},
             "drum": {"radius_m": 0.03, "length_m": 0.04},
             "rotor": {"hub_radius_m": 0.005, "blades": 2, "thickness_m": 0.002, "tip_radius_m": 0.02,
                       "axial_width_m": 0.01, "rpm": 600.0}}
    (folder / "scene.json").write_text(json.dumps(scene))
    rows = [{"frame": f, "t_s": 0.1 + f / 1000.0, "particle": p, "x_m": 0.005 * p, "y_m": 0.012 * (1 - 2 * p),
             "z_m": 0.01 + 0.0005 * f} for f in range(frames) for p in range(2)]
    pd.DataFrame(rows).to_parquet(folder / "trajectories.parquet")
    return folder


def test_own_render_of_a_run_takes_its_scene_and_is_cached(load_benchmark, tmp_path):
    import json

    import pandas as pd

    tc = load_benchmark("track_chamber")
    run = _tiny_run(tmp_path / "run", frames=3)
    clip = tc.render_own_run(tmp_path, run, 2, seed=5)
    assert clip.name == "own-s5"
    truth = json.loads((clip / "truth.json").read_text())
    assert truth["frame_count"] == 2  # only the frames asked for
    assert truth["camera"]["model"] == "orthographic"
    # the scene's drum fills the frame and its ball radius sets the balls' size in pixels
    rows = pd.read_csv(clip / "truth_tracks.csv")
    assert rows["r_px"].iloc[0] == pytest.approx(truth["px_per_m"] * 0.004)
    assert truth["px_per_m"] == pytest.approx(0.47 * 800 / 0.03)
    stamp = (clip / "truth.json").stat().st_mtime_ns
    assert tc.render_own_run(tmp_path, run, 2, seed=5) == clip
    assert (clip / "truth.json").stat().st_mtime_ns == stamp  # cached: not rendered again
    # a longer clip than the cached one is rendered again
    assert json.loads((tc.render_own_run(tmp_path, run, 3, seed=5) / "truth.json").read_text())["frame_count"] == 3
    with pytest.raises(ValueError, match="no trajectory rows"):
        tc.render_own_run(tmp_path / "other", run, 0, seed=5)


def test_own_look_clip_is_the_run_of_that_seed(load_benchmark, tmp_path, monkeypatch):
    seeds = load_benchmark("track_chamber_seeds")
    asked = []

    def fake_simulate(work, n_frames):
        asked.append((seeds.tc.POV_RUN["seed"], n_frames))
        return _tiny_run(work / f"run_{seeds.tc.POV_RUN['seed']}", frames=n_frames)

    monkeypatch.setattr(seeds.tc, "simulate_run", fake_simulate)
    clip = seeds.clip_for(tmp_path, 11, "own", 2)
    assert clip == tmp_path / "own-s11" and asked == [(11, 2)]
    assert seeds.tc.POV_RUN["seed"] == 7  # put back
    assert seeds.clip_for(tmp_path, 11, "own", 2) == clip and len(asked) == 1  # cached: no new run
