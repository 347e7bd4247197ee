"""``ballmill demo``: the whole chain on samples the toolkit makes itself.

Steps (each a public function of its package, called as a notebook user would):

1. render two drop tests with a known viscoelastic restitution law (``data_samples``);
2. track them (``tracking``, drop mode);
3. measure the impacts and fit an e_n(v) curve (``restitution``);
4. simulate a rotor mill (drum, 4 blades at 300 rpm) whose contacts use that curve
   (``simulator``), smooth balls;
5. simulate the same mill with rough balls (e_t = 0.6) as a stand-in for the experiment,
   render that run as a chamber video and track it (chamber mode);
6. compare the simulation with the tracked "experiment": metrics, report and rerun recording.

Everything is written under a temporary folder next to ``out_dir`` and renamed at the
end, so a folder named ``out_dir`` is always a complete demo.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
import uuid
from pathlib import Path

#: Restitution law of the rendered drop tests (physics.md 2.2, viscoelastic rational form).
DROP_LAW = {"model": "viscoelastic", "beta_v": 0.08}
DROP_HEIGHTS_M = (0.03, 0.12)
DROP_FPS = 1500.0
DROP_PX_PER_M = 4000.0
MILL_FPS = 1000.0
#: The rotor of the demo mill (physics.md section 6 geometry), slow enough to track at MILL_FPS.
ROTOR = {"hub_radius_m": 0.015, "blades": 4, "thickness_m": 0.005, "tip_radius_m": 0.050,
         "axial_width_m": 0.025, "rpm": 300.0}
BALL_RADIUS_M = 0.0025


def _mill_scene(curve_path: Path, e_t: float, seed: int, n_balls: int, duration_s: float) -> dict:
    curve = {"curve": str(curve_path)}
    return {
        "scene": {"type": "mill", "duration_s": duration_s, "seed": seed},
        "balls": {"count": n_balls, "radius_m": BALL_RADIUS_M, "density_kg_m3": 7800.0, "speed_mps": 1.0},
        "drum": {"radius_m": 0.065, "length_m": 0.15},
        "rotor": dict(ROTOR),
        "gravity": {"g_mps2": 9.81},
        "contact": {
            "ball_ball": {"e_n": curve, "e_t": e_t},
            "ball_wall": {"e_n": curve, "e_t": e_t},
            "ball_rotor": {"e_n": curve, "e_t": e_t},
        },
        "output": {"frame_interval_s": 1.0 / MILL_FPS},
    }


def demo(out_dir: str = "demo_output", *, force: bool = False, n_balls: int = 300,
         duration_s: float = 0.25, progress: bool | None = None) -> dict:
    """Run the demonstration chain and return the paths it wrote.

    Parameters
    ----------
    out_dir : str
        Folder for every output of the demo.
    force : bool
        Replace ``out_dir`` if it exists and is not empty.
    n_balls : int
        Balls in the simulated drum.
    duration_s : float
        Simulated time of each mill run, s.
    progress : bool, optional
        Progress bars of the steps (default: when stderr is a terminal).

    Returns
    -------
    dict
        Name of each product -> its path.
    """
    from data_samples.chamber import options_from_run
    from data_samples.render import render_chamber, render_drop
    from restitution import restitution_files
    from simulator import simulate
    from tracking.track import track

    from compare.pipeline import compare

    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not force:
        raise FileExistsError(f"--out {str(out)!r}: exists and is not empty (use --force to replace it)")
    if progress is None:
        progress = sys.stderr.isatty()
    stage = out.parent / f".{out.name}.{uuid.uuid4().hex[:8]}.tmp"
    stage.mkdir(parents=True)
    t_start = time.perf_counter()

    def step(text):
        print(f"[{time.perf_counter() - t_start:6.1f} s] {text}", file=sys.stderr, flush=True)

    try:
        drops = stage / "drop_tests"
        track_files = []
        for k, h in enumerate(DROP_HEIGHTS_M):
            look = "backlit" if k % 2 == 0 else "frontlit"
            step(f"render drop test {k + 1}/{len(DROP_HEIGHTS_M)} ({look}, from {h * 100:.0f} cm)")
            res = render_drop(
                drops / f"drop_{k + 1}_{look}", law=DROP_LAW, drop_height_m=h, fps=DROP_FPS,
                px_per_m=DROP_PX_PER_M, width_px=320, height_px=640, duration_s=0.5, look=look,
                seed=k, progress=progress,
            )
            step(f"track drop test {k + 1}")
            tracks = track(res.video_path, px_per_m=DROP_PX_PER_M, mode="drop", progress=progress)
            path = res.out_dir / "tracks.csv"
            tracks.to_csv(path, index=False)
            track_files.append(path)

        step("restitution: impacts and the fitted e_n(v) curve")
        rest_dir = stage / "restitution"
        rest_dir.mkdir()
        curve_path = rest_dir / "curve.json"
        rest = restitution_files(
            [str(p) for p in track_files], DROP_FPS, DROP_PX_PER_M, rest_dir / "impacts.csv",
            curve=curve_path, plot=rest_dir / "restitution.png", table=rest_dir / "table.csv",
        )

        step(f"simulate the rotor mill with the fitted curve ({n_balls} balls, {duration_s} s, smooth balls)")
        run_sim = stage / "run_simulation"
        simulate(_mill_scene(curve_path.resolve(), 1.0, 1, n_balls, duration_s), run_sim, progress=progress)
        step("simulate the stand-in experiment (rough balls, e_t = 0.6)")
        run_exp = stage / "run_experiment"
        simulate(_mill_scene(curve_path.resolve(), 0.6, 2, n_balls, duration_s), run_exp, progress=progress)

        step("render the experiment as a chamber video")
        chamber = render_chamber(stage / "chamber_video", run_exp, fps=MILL_FPS, progress=progress,
                                 **options_from_run(run_exp))
        step("track the chamber video")
        # the user knows the ball size and the camera scale: tell the tracker the radius in pixels
        r_px = BALL_RADIUS_M * chamber.truth["camera"]["px_per_m"]
        ch_tracks = track(chamber.video_path, fps=MILL_FPS, mode="chamber", ball_radius_px=r_px,
                          progress=progress)
        ch_tracks_path = stage / "chamber_video" / "tracks.csv"
        ch_tracks.to_csv(ch_tracks_path, index=False)

        step("compare simulation and tracked experiment: metrics, report, recording")
        compare(run_sim, ch_tracks_path, stage / "comparison", video=chamber.video_path,
                progress=progress)

        if out.exists():
            shutil.rmtree(out)
        stage.rename(out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise

    fit = rest.get("fit")
    summary = {
        "drop_law": DROP_LAW,
        "fitted_law": getattr(fit, "chosen", None),
        "impacts": int(len(rest["impacts"])),
        "elapsed_s": round(time.perf_counter() - t_start, 1),
    }
    (out / "demo.json").write_text(json.dumps(summary, indent=2))
    products = {
        "drop_tests": out / "drop_tests",
        "impacts": out / "restitution" / "impacts.csv",
        "curve": out / "restitution" / "curve.json",
        "restitution_plot": out / "restitution" / "restitution.png",
        "simulation_run": out / "run_simulation",
        "experiment_run": out / "run_experiment",
        "chamber_video": out / "chamber_video",
        "report": out / "comparison" / "report" / "report.md",
        "recording": out / "comparison" / "recording.rrd",
        "metrics": out / "comparison" / "metrics.json",
    }
    return {k: str(v) for k, v in products.items()}
