"""Renderer command line, bad input, atomic output folders and video containers."""

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ballmill
from data_samples import output
from data_samples.render import render_drop

SMALL = dict(radius_m=0.002, px_per_m=3000.0, fps=1000.0, width_px=64, height_px=120,
             drop_height_m=0.01, duration_s=0.01, progress=False)


def listing(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("argv, needle", [
    (["--radius-m", "-1"], "radius_m = -1.0: must be > 0"),
    (["--e-n", "1.2"], "e_n = 1.2: must be within [0, 1]"),
    (["--fps", "0"], "fps = 0.0: must be > 0"),
    (["--e-t", "1.5"], "e_t = 1.5: must be within [-1, 1]"),
    (["--bit-depth", "12", "--video-format", "mp4"], "bit_depth = 12 with video_format = 'mp4'"),
    (["--drop-height-m", "5"], "drop_height_m = 5"),
    (["--law", "nope.json"], "law = 'nope.json': curve file not found"),
])
def test_bad_input_one_line_error_and_nothing_written(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    rc = ballmill.main(["render", "drop", "--out", str(out), "--quiet"] + argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and needle in err, err
    assert listing(tmp_path) == []  # no output folder, no temporary folder


def test_non_empty_out_dir_needs_force(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    rc = ballmill.main(["render", "drop", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--force" in err and str(out) in err and len(err.splitlines()) == 1
    assert listing(out) == ["keep.txt"] and listing(tmp_path) == ["out"]
    res = render_drop(out, force=True, **SMALL)
    assert listing(out) == ["frames", "truth.json", "truth_tracks.csv", "video.json"]
    assert res.truth["frame_count"] == 11 and listing(tmp_path) == ["out"]


def test_failure_mid_render_leaves_nothing(tmp_path, monkeypatch):
    orig = output.FrameSink.write

    def flaky(self, frame):
        if self.count == 3:
            raise OSError("disk full (simulated)")
        orig(self, frame)

    monkeypatch.setattr(output.FrameSink, "write", flaky)
    with pytest.raises(OSError, match="disk full"):
        render_drop(tmp_path / "out", **SMALL)
    assert listing(tmp_path) == []


def test_cli_help_and_a_render(tmp_path, capsys):
    with pytest.raises(SystemExit) as ex:
        ballmill.main(["render", "drop", "--help"])
    assert ex.value.code == 0
    text = capsys.readouterr().out
    for opt in ("--radius-m", "--fps", "--e-n", "--roll-deg", "--force", "--video-format"):
        assert opt in text
    assert "(m/s" in text and "(px/m)" in text
    out = tmp_path / "cli"
    rc = ballmill.main(["render", "drop", "--out", str(out), "--quiet", "--width-px", "64",
                        "--height-px", "120", "--px-per-m", "3000", "--radius-m", "0.002",
                        "--drop-height-m", "0.01", "--duration-s", "0.005", "--beta-v", "0.05"])
    assert rc == 0
    truth = json.loads((out / "truth.json").read_text())
    assert truth["law"] == {"model": "viscoelastic", "params": {"beta_v": 0.05}}
    assert str(out) in capsys.readouterr().out


@pytest.mark.parametrize("fmt, depth", [("mp4", 8), ("avi", 8), ("mkv", 8), ("mkv", 12),
                                        ("png", 12)])
def test_video_containers_hold_every_frame_and_true_fps(tmp_path, fmt, depth):
    kw = dict(SMALL, fps=2000.0, duration_s=0.01)
    res = render_drop(tmp_path / fmt, video_format=fmt, bit_depth=depth, **kw)
    side = json.loads((res.out_dir / "video.json").read_text())
    assert side["fps"] == 2000.0 == res.truth["fps"] and side["frame_count"] == 21
    if fmt == "avi":
        assert side["container_fps"] <= 1000  # AVI headers cannot hold more
    if fmt == "png":
        frames = [cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
                  for f in sorted(res.video_path.glob("frame_*.png"))]
    else:
        cap = cv2.VideoCapture(str(res.video_path), cv2.CAP_FFMPEG,
                               [cv2.CAP_PROP_CONVERT_RGB, 0] if depth == 12 else [])
        frames = []
        while True:
            ok, f = cap.read()
            if not ok:
                break
            frames.append(f)
    assert len(frames) == 21
    f = np.asarray(frames[0])
    if depth == 12:
        assert f.dtype == np.uint16 and f.max() <= 4095 and f.max() > 255
    else:
        assert f.dtype == np.uint8


# every option with a range: a value outside it is refused before anything is written
_BAD = {
    "radius_m": st.one_of(st.floats(max_value=0.0), st.just(float("nan"))),
    "e_n": st.one_of(st.floats(min_value=1.0, exclude_min=True, allow_infinity=False),
                     st.floats(max_value=0.0, exclude_max=True, allow_infinity=False)),
    "e_t": st.floats(min_value=1.0, exclude_min=True, allow_infinity=False),
    "fps": st.floats(max_value=0.0),
    "supersample": st.integers(min_value=17, max_value=10**6) | st.integers(max_value=0),
    "noise_sigma": st.floats(max_value=0.0, exclude_max=True, allow_infinity=False),
    "px_per_m": st.floats(max_value=0.0),
    "roll_deg": st.floats(min_value=45.0, exclude_min=True, allow_infinity=False),
    "width_px": st.integers(max_value=15),
}


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_any_out_of_range_option_is_refused_and_writes_nothing(data):
    import tempfile
    from pathlib import Path

    name = data.draw(st.sampled_from(sorted(_BAD)))
    value = data.draw(_BAD[name])
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        with pytest.raises(ValueError) as ex:
            render_drop(root / "out", **dict(SMALL, **{name: value}))
        msg = str(ex.value)
        assert msg.startswith(f"{name} = ") and "\n" not in msg
        assert listing(root) == []
