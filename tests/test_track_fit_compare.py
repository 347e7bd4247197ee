"""Two fits of one ball judged on the same pixels (tracking.fit_compare) against a plain numpy version."""

import numpy as np
import pytest

from tracking.fit_compare import common_rms
from tracking.refine import _NP, _eval, fit_disks


def _disk_frame(h=80, w=70, cx=33.3, cy=41.7, r=12.0, seed=1):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    d = np.hypot(xx - cx, yy - cy)
    img = 0.8 - 0.6 / (1.0 + np.exp(-(r - d) / 0.5)) + rng.normal(0.0, 0.01, (h, w))
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def _naive(frame, pa, sa, pb, sb, scale, plate, inner, outer, shaded):
    h, w = frame.shape
    jm = np.empty((1, _NP))
    ea, eb = [], []
    for y in range(h):
        for x in range(w):
            if plate is not None and y > plate[0] + plate[1] * x - 0.5:
                continue
            da, db = np.hypot(x - pa[0], y - pa[1]), np.hypot(x - pb[0], y - pb[1])
            if da < inner * pa[2] or db < inner * pb[2]:
                continue
            if da > pa[2] + outer and db > pb[2] + outer:
                continue
            v = frame[y, x] * scale
            ea.append(v - _eval(pa, float(x), float(y), sa[0], sa[1], shaded, jm, 0, False))
            eb.append(v - _eval(pb, float(x), float(y), sb[0], sb[1], shaded, jm, 0, False))
    return np.sqrt(np.mean(np.square(ea))), np.sqrt(np.mean(np.square(eb))), len(ea)


@pytest.mark.parametrize("plate", [None, (50.0, 0.05)])
def test_common_rms_equals_the_plain_sum_and_prefers_the_fit_on_the_ball(plate):
    frame = _disk_frame()
    starts = np.array([[33.0, 41.0, 12.0], [33.3, 45.0, 12.0]])
    out, par = fit_disks(frame, starts[:1], scale=1 / 255, fix_radius=True, return_params=True, plate_line=plate)
    on = par[0]
    assert abs(on[0] - 33.3) < 0.1 and abs(on[1] - 41.7) < 0.1
    off = on.copy()
    off[1] += 3.3  # the same disk 3.3 px below the ball
    got = common_rms(frame, on, starts[0], off, starts[1], scale=1 / 255, plate_line=plate,
                     inner_frac=0.5, outer_px=3.0)
    want = _naive(frame, on, starts[0], off, starts[1], 1 / 255, plate, 0.5, 3.0, False)
    assert got[2] == want[2] > 100
    assert np.allclose(got[:2], want[:2], rtol=1e-12)
    assert got[0] < 0.5 * got[1]
    # symmetric in its two arguments
    back = common_rms(frame, off, starts[1], on, starts[0], scale=1 / 255, plate_line=plate)
    assert np.allclose(back[:2], got[1::-1], rtol=1e-12) and back[2] == got[2]


def test_common_rms_refuses_wrong_shapes_and_models():
    frame = _disk_frame()
    p = np.zeros(_NP)
    with pytest.raises(ValueError, match="params of shapes"):
        common_rms(frame, p[:5], (0, 0), p, (0, 0))
    with pytest.raises(ValueError, match="model = 'disk'"):
        common_rms(frame, p, (0, 0), p, (0, 0), model="disk")
