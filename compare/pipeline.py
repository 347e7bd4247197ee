"""``ballmill compare``: a simulation run against a tracked chamber video, as numbers, a report and a recording.

:func:`compare` is the Python function behind the command. Inputs (design.md file contracts):

* ``RUN/trajectories.parquet`` (``frame, t_s, particle, x_m, y_m, z_m, vx_mps, vy_mps, vz_mps``),
  optionally ``RUN/summary.json`` and ``RUN/timeseries.csv`` (motor power, if it has a column
  whose name contains ``power``);
* the tracks table of the video (``frame, t_s, particle, x_px, y_px[, r_px]``), .csv or .parquet;
* the camera: a JSON file (:meth:`ChamberCamera.to_dict`, or a renderer ``truth.json`` with a
  ``camera`` object), or fitted from a frame of ``--video``;
* the mill geometry: a JSON file (:meth:`MillGeometry.to_dict`, or ``truth.json`` with a
  ``geometry`` object); else the drum and rotor of ``RUN/scene.json``; else the
  assumed chamber of physics.md section 6.

Output folder (written under a temporary name, renamed when complete)::

    OUT/metrics.json     compare_motion's result, plus inputs, camera, geometry and the run summary
    OUT/report/          report.md with PNG plots
    OUT/recording.rrd    video, tracked and simulated balls, 3-D mill, series (open with `rerun FILE`)
"""

from __future__ import annotations

import json
import shutil
import sys
import uuid
from pathlib import Path

import numpy as np
import pandas as pd

from compare.camera import ChamberCamera
from compare.geometry import MillGeometry

__all__ = ["compare"]

TRAJ_COLUMNS = ("frame", "t_s", "particle", "x_m", "y_m", "z_m")
TRACK_COLUMNS = ("frame", "t_s", "particle", "x_px", "y_px")


def _read_table(path_or_df, what: str, columns) -> pd.DataFrame:
    if isinstance(path_or_df, pd.DataFrame):
        df = path_or_df
    else:
        path = Path(path_or_df)
        if not path.is_file():
            raise FileNotFoundError(f"{what} {path}: file not found")
        suffix = path.suffix.lower()
        if suffix == ".parquet":
            df = pd.read_parquet(path)
        elif suffix == ".csv":
            df = pd.read_csv(path)
        else:
            raise ValueError(f"{what} {path}: allowed are .csv and .parquet tables")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{what}: missing columns {missing}; needed are {list(columns)}")
    if len(df) == 0:
        raise ValueError(f"{what}: the table has no rows")
    return df


def _read_json_object(value, what: str, key: str) -> dict:
    """A dict given directly, or read from a JSON file; a file with a ``key`` object uses that."""
    if isinstance(value, dict):
        d = value
    else:
        path = Path(value)
        if not path.is_file():
            raise FileNotFoundError(f"{what} {path}: file not found")
        try:
            d = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{what} {path}: not valid JSON ({exc})") from None
    if isinstance(d, dict) and isinstance(d.get(key), dict):
        d = d[key]
    if not isinstance(d, dict):
        raise ValueError(f"{what}: expected a JSON object")
    return d


def _run_scene(run_dir: Path):
    """The validated scene the simulator stored in RUN/scene.json, or None."""
    path = run_dir / "scene.json"
    if not path.is_file():
        return None
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return d if isinstance(d, dict) else None


def _power_series(run_dir: Path):
    """(t_s, power_W, column) from RUN/timeseries.csv, if a power column exists."""
    path = run_dir / "timeseries.csv"
    if not path.is_file():
        return None
    ts = pd.read_csv(path)
    cols = [c for c in ts.columns if "power" in c.lower()]
    if "t_s" not in ts.columns or not cols:
        return None
    preferred = [c for c in cols if "in" in c.lower()] or cols
    return ts["t_s"].to_numpy(float), ts[preferred[0]].to_numpy(float), preferred[0]


def compare(
    run_dir,
    tracks,
    out_dir,
    *,
    video=None,
    camera=None,
    geometry=None,
    fit_frame: int = 0,
    ball_radius_m: float | None = None,
    depth_m: float | None = None,
    n_boot: int = 500,
    seed: int = 0,
    frame_stride: int = 1,
    bootstrap_by: str = "track",
    recording: bool = True,
    max_recording_frames: int = 2000,
    force: bool = False,
    progress: bool | None = None,
) -> dict:
    """Compare a simulation run with a tracked chamber video; write metrics, report and recording.

    Parameters
    ----------
    run_dir : str or Path
        Simulator run folder (needs ``trajectories.parquet``).
    tracks : str, Path or DataFrame
        Tracks of the chamber video (pixels).
    out_dir : str or Path
        Output folder; must not exist unless ``force``.
    video : str or Path, optional
        The tracked video (file or frame folder): for the camera fit and the recording.
    camera : dict, str or Path, optional
        Camera model (JSON); if not given it is fitted on frame ``fit_frame`` of ``video``.
    geometry : dict, str or Path, optional
        Mill geometry (JSON); default the drum of ``RUN/scene.json``, else
        :meth:`MillGeometry.simple_rotor`.
    ball_radius_m : float, optional
        Ball radius, m; default a ``radius_m`` column of the trajectories, else the scene's, else 0.0025.
    depth_m : float, optional
        Simulated balls count as seen when their centre is at most this far behind the wall, m.
        Default: no depth limit, only occlusion by blades and nearer balls decides (what the
        chamber renderer draws); set it for a real camera whose light or focus reaches less deep.
    n_boot, seed, frame_stride, bootstrap_by :
        As in :func:`compare.motion.compare_motion`.
    recording : bool
        Write ``recording.rrd``.
    max_recording_frames : int
        Log at most this many frames (evenly spaced) into the recording.
    force : bool
        Replace an existing ``out_dir``.
    progress : bool, optional
        Show progress on stderr (default: when stderr is a terminal).

    Returns
    -------
    dict
        ``out_dir``, ``metrics``, ``report``, ``recording`` (paths as str) and ``result``.
    """
    from tqdm import tqdm

    from compare.camera import fit_camera_from_image
    from compare.motion import compare_motion
    from compare.observe import observe_trajectories
    from compare.report import write_report

    run_dir = Path(run_dir)
    out_dir = Path(out_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"RUN {run_dir}: not a folder")
    if out_dir.exists() and not force:
        raise FileExistsError(f"--out {out_dir}: exists; choose a new folder or pass --force")
    if depth_m is not None and not depth_m >= 0:
        raise ValueError(f"--depth-m {depth_m}: must be >= 0 m")
    if int(max_recording_frames) < 1:
        raise ValueError(f"--max-recording-frames {max_recording_frames}: must be >= 1")
    if progress is None:
        progress = sys.stderr.isatty()
    steps = tqdm(total=5, desc="compare", disable=not progress, file=sys.stderr)

    traj = _read_table(run_dir / "trajectories.parquet", "RUN/trajectories.parquet", TRAJ_COLUMNS)
    trk = _read_table(tracks, "TRACKS", TRACK_COLUMNS)
    scene = _run_scene(run_dir)
    geom_note = "given"
    if geometry is not None:
        geom = MillGeometry.from_dict(_read_json_object(geometry, "--geometry", "geometry"))
    elif scene is not None and isinstance(scene.get("drum"), dict):
        drum = scene["drum"]
        if scene.get("rotor"):
            from simulator.rotor_geometry import rotor_from_dict

            try:
                rotor = rotor_from_dict(scene["rotor"])
            except ValueError as exc:
                raise ValueError(f"RUN/scene.json: {exc} (or pass the mill geometry as --geometry JSON)") from None
            geom = MillGeometry.from_rotor(rotor, float(drum["radius_m"]), float(drum["length_m"]))
            geom_note = "from RUN/scene.json (drum and rotor)"
        else:
            geom = MillGeometry(drum_radius_m=float(drum["radius_m"]), drum_length_m=float(drum["length_m"]))
            geom_note = "from RUN/scene.json (drum, no rotor)"
    else:
        geom = MillGeometry.simple_rotor()
        geom_note = "assumed: physics.md section 6 chamber (pass --geometry to set it)"
    if ball_radius_m is None:
        if "radius_m" in traj.columns:
            ball_radius_m = float(np.median(traj["radius_m"]))
        elif scene is not None and "radius_m" in (scene.get("balls") or {}):
            ball_radius_m = float(scene["balls"]["radius_m"])
        else:
            ball_radius_m = 0.0025
    steps.update()

    fit_info = None
    if camera is not None:
        cam = ChamberCamera.from_dict(_read_json_object(camera, "--camera", "camera"))
    elif video is not None:
        from compare.frames import read_frame

        fit = fit_camera_from_image(read_frame(video, fit_frame), geom.drum_radius_m, wall_x_m=geom.wall_x_m,
                                    hub_radius_m=geom.hub_radius_m or None)
        cam = fit.camera
        fit_info = {"frame": int(fit_frame), "rim_radius_px": fit.rim_radius_px, "rim_rms_px": fit.rim_rms_px,
                    "rim_inliers": fit.rim_inliers, "rotor_offset_px": fit.rotor_offset_px}
    else:
        raise ValueError("--camera / --video: give a camera JSON or the video to fit the camera on")
    steps.update()

    if depth_m is None:
        depth_m = float(geom.drum_length_m)
    sim2d = observe_trajectories(traj, cam, geom, ball_radius_m, depth_m=depth_m)
    if len(sim2d) == 0:
        raise ValueError(f"--depth-m {depth_m}: no simulated ball is seen within {depth_m} m of the wall")
    result = compare_motion(sim2d, trk, cam, geom.drum_radius_m, depth_m=ball_radius_m, n_boot=n_boot,
                            seed=seed, frame_stride=frame_stride, bootstrap_by=bootstrap_by)
    summary_path = run_dir / "summary.json"
    result["inputs"] = {
        "run_dir": str(run_dir), "tracks": str(tracks) if not isinstance(tracks, pd.DataFrame) else "<DataFrame>",
        "video": None if video is None else str(video), "ball_radius_m": ball_radius_m,
        "visible_depth_m": depth_m, "geometry": geom_note, "camera_fit": fit_info,
    }
    result["geometry"] = geom.to_dict()
    result["run_summary"] = json.loads(summary_path.read_text()) if summary_path.is_file() else None
    steps.update()

    tmp = out_dir.with_name(f".{out_dir.name}.{uuid.uuid4().hex[:8]}.partial")
    tmp.mkdir(parents=True)
    try:
        (tmp / "metrics.json").write_text(json.dumps(result, indent=1, allow_nan=True))
        write_report(result, tmp / "report", title=f"ballmill compare: {run_dir.name} vs tracked video")
        steps.update()
        if recording:
            _write_recording(tmp / "recording.rrd", result, trk, sim2d, traj, geom, cam, ball_radius_m, run_dir,
                             video, max_recording_frames)
        steps.update()
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        steps.close()
    return {
        "out_dir": str(out_dir),
        "metrics": str(out_dir / "metrics.json"),
        "report": str(out_dir / "report" / "report.md"),
        "recording": str(out_dir / "recording.rrd") if recording else None,
        "result": result,
    }


def _write_recording(path, result, trk, sim2d, traj, geom, cam, ball_radius_m, run_dir, video, max_frames):
    from compare.recording import write_recording

    frames = np.unique(trk["frame"].to_numpy())
    if frames.size > max_frames:
        frames = frames[np.linspace(0, frames.size - 1, max_frames).round().astype(int)]
    keep = set(frames.tolist())
    t_of = trk.drop_duplicates("frame").set_index("frame")["t_s"]
    trk_k = trk[trk["frame"].isin(keep)]
    # the run's frame times need not be bit-equal to the video's: take the nearest run frame
    run_t = np.unique(traj["t_s"].to_numpy(float))
    want = np.unique(trk_k["t_s"].to_numpy(float))
    idx = np.clip(np.searchsorted(run_t, want), 1, run_t.size - 1) if run_t.size > 1 else np.zeros(want.size, int)
    if run_t.size > 1:
        idx = np.where(np.abs(run_t[idx - 1] - want) <= np.abs(run_t[idx] - want), idx - 1, idx)
    sim_times = np.unique(run_t[idx])
    sim_k = sim2d[np.isin(sim2d["t_s"].to_numpy(float), sim_times)]
    traj_k = traj[np.isin(traj["t_s"].to_numpy(float), sim_times)]
    series = {"median_speed": {}}
    for name, source in (("simulated", "simulation"), ("tracked", "experiment")):
        m = result["median_speed"][name]
        series["median_speed"][source] = (np.asarray(m["t_s"]), np.asarray(m["median_speed_mps"]))
    power = _power_series(run_dir)
    if power is not None:
        series["motor_power"] = {"simulation": power[:2]}
    frames_iter = None
    if video is not None:
        from compare.frames import iter_frames

        frames_iter = ((float(t_of[i]), img) for i, img in iter_frames(video, frames) if i in t_of.index)
    write_recording(path, video=frames_iter, tracks=trk_k, simulated_2d=sim_k, trajectories=traj_k,
                    geometry=geom, camera=cam, ball_radius_m=ball_radius_m, series=series)
