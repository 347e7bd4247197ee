"""The drop test's camera mapping: roll, plate line and mirror behave as documented."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from data_samples.drop_camera import DropCamera


@settings(max_examples=50, deadline=None)
@given(roll=st.floats(-45, 45), ox=st.floats(0, 600), oy=st.floats(0, 700),
       X=st.floats(-0.1, 0.1), Y=st.floats(0, 0.2))
def test_mapping_roll_plate_and_mirror(roll, ox, oy, X, Y):
    cam = DropCamera(5000.0, 800, (ox, oy), roll)
    x, y, xm, ym = cam.to_image(X, Y)
    # pixels and image metres agree with the ground-rule convention
    assert math.isclose(xm, x / 5000.0, abs_tol=1e-12)
    assert math.isclose(ym, (799 - y) / 5000.0, abs_tol=1e-12)
    # distances are kept (a rotation and a shift), and the origin sits at origin_px
    x0, y0, _, _ = cam.to_image(0.0, 0.0)
    assert math.isclose(x0, ox, abs_tol=1e-9) and math.isclose(y0, oy, abs_tol=1e-9)
    assert math.isclose(math.hypot(x - x0, y - y0), 5000.0 * math.hypot(X, Y), rel_tol=1e-9,
                        abs_tol=1e-9)
    # a fall (-Y) runs along (sin roll, cos roll) in pixels
    x1, y1, _, _ = cam.to_image(X, Y - 0.01)
    r = math.radians(roll)
    assert np.allclose([(x1 - x) / 50.0, (y1 - y) / 50.0], [math.sin(r), math.cos(r)])
    # the mirror is an involution, fixes the plate line and sends (X, Y) to (X, -Y)
    a, b = cam.mirror()
    p = np.array([x, y])
    q = a @ p + b
    assert np.allclose(a @ q + b, p)
    xp, yp, _, _ = cam.to_image(X, 0.0)
    assert np.allclose(a @ np.array([xp, yp]) + b, [xp, yp])
    xr, yr, _, _ = cam.to_image(X, -Y)
    assert np.allclose(q, [xr, yr], atol=1e-9)
