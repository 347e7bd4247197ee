"""The shipped samples exist, are complete, and are what their recipe renders."""

import json

import pandas as pd
import pytest

from data_samples.samples import NAMES, sample_path, sample_video
from data_samples.samples.make import make


@pytest.mark.parametrize("name", NAMES)
def test_sample_is_complete(name):
    folder = sample_path(name)
    truth = json.loads((folder / "truth.json").read_text())
    side = json.loads((folder / "video.json").read_text())
    tracks = pd.read_csv(folder / "truth_tracks.csv")
    assert sample_video(name).exists()
    assert side["frame_count"] == truth["frame_count"] == tracks.frame.max() + 1
    assert side["fps"] == truth["fps"]
    if truth["kind"] == "drop":
        assert len(truth["impacts"]) >= 1 and tracks.particle.nunique() == 1
        assert len(list(sample_video(name).glob("frame_*.png"))) == truth["frame_count"] \
            if truth["video_format"] == "png" else True
    else:
        assert tracks.particle.nunique() == 100


def test_sample_recipe_reproduces_the_shipped_chamber(tmp_path):
    res = make("chamber", tmp_path)
    shipped = sample_path("chamber")
    for name in ("truth.json", "truth_tracks.csv"):
        assert (res.out_dir / name).read_bytes() == (shipped / name).read_bytes()
    new, old = sorted(res.video_path.iterdir()), sorted((shipped / "frames").iterdir())
    assert [p.name for p in new] == [p.name for p in old]
    assert new[7].read_bytes() == old[7].read_bytes()


def test_unknown_sample_name():
    with pytest.raises(ValueError, match="allowed are"):
        sample_path("nope")
