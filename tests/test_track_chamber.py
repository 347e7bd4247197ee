"""Chamber mode end to end on a small rendered clip (many balls, blades, drum rim)."""

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import linear_sum_assignment

from tracking.track import COLUMNS, track

render = pytest.importorskip("data_samples.render")
synthetic = pytest.importorskip("data_samples.synthetic")


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    tracks = synthetic.chamber_tracks(40, 25, 2000.0, seed=2)
    return render.render_chamber(tmp_path_factory.mktemp("chamber") / "c", tracks, fps=2000.0,
                                 width_px=320, height_px=320, seed=2, progress=False)


def _score(df, truth):
    r = truth["r_px"].median()
    tp = fn = fp = 0
    errs, pairs = [], []
    for f, tg in truth.groupby("frame"):
        dg = df[df["frame"] == f]
        d = np.hypot(tg.x_px.to_numpy()[:, None] - dg.x_px.to_numpy()[None, :],
                     tg.y_px.to_numpy()[:, None] - dg.y_px.to_numpy()[None, :])
        ri, ci = linear_sum_assignment(np.where(d < 0.5 * r, d, 1e6))
        ok = d[ri, ci] < 0.5 * r
        ri, ci = ri[ok], ci[ok]
        vis = tg.visible_fraction.to_numpy()
        tp += (vis[ri] >= 0.6).sum()
        fn += (vis >= 0.6).sum() - (vis[ri] >= 0.6).sum()
        fp += len(dg) - len(ci)
        errs.extend(d[ri, ci][vis[ri] >= 0.6])
        pairs.extend(zip(tg.particle.to_numpy()[ri], dg.particle.to_numpy()[ci]))
    p = pd.DataFrame(pairs, columns=["t", "d"])
    switches = sum(int((g.d.to_numpy()[1:] != g.d.to_numpy()[:-1]).sum()) for _, g in p.groupby("t", sort=False))
    return tp / (tp + fn), tp / (tp + fp), float(np.sqrt(np.mean(np.square(errs)))), 100 * switches / len(p)


def test_chamber_recall_precision_and_ids(clip):
    df = track(clip.video_path, mode="chamber", progress=False)
    assert list(df.columns) == COLUMNS + ["filled"] and df["filled"].dtype == bool
    assert df["filled"].mean() < 0.1  # filled rows are the frames of bridged gaps, a few
    truth = pd.read_csv(clip.truth_tracks_path)
    recall, precision, rms, switches = _score(df, truth)
    assert recall >= 0.95 and precision >= 0.98
    assert rms < 0.3
    assert switches < 0.5
    drum = df.attrs["drum_px"]
    assert drum is not None and abs(drum[0] - 159.5) < 3 and abs(drum[1] - 159.5) < 3
