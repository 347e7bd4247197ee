"""Chamber mode: many balls behind the transparent end wall, blades passing in front.

Per frame:

1. candidates: circles found by the gradient Hough transform (robust to
   touching balls, which merge in any threshold map), restricted to the drum
   interior, plus the predicted positions of tracks that no circle explains
   (a ball half hidden by a blade still gets a chance);
2. every candidate is refined by the disk fit (shaded model by default) with
   pixels outside the drum masked and pixels that belong to a neighbouring
   candidate's disk excluded; fits that fail, change radius a lot, or explain
   the pixels poorly are dropped;
3. duplicates (two candidates that converged onto one ball) are merged and
   the rest linked by :class:`tracking.link.Linker` (optimal assignment with
   gating, gaps bridged for a few frames).

The drum interior is found in the first frame (the largest bright region, its
outline fitted by a circle) unless given as ``(x_px, y_px, r_px)``; the
ball radius is estimated from the first frame's circles unless given.
"""

from __future__ import annotations

import math

import numpy as np

from .detect import to_uint8
from .link import Linker
from .refine import N_FIT, OK, fit_disks


def find_drum(frame8: np.ndarray):
    """The drum's interior circle ``(x_px, y_px, r_px)`` in a uint8 frame, or None.

    The interior is the largest region brighter than Otsu's threshold (holes
    from the hub, blades and balls filled); its outline is fitted with a
    least-squares circle.
    """
    import cv2

    _, binary = cv2.threshold(frame8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    if n < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region = (labels == k).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    pts = max(contours, key=len).reshape(-1, 2).astype(float)
    if len(pts) < 20:
        return None
    # Kasa fit: x^2 + y^2 + D x + E y + F = 0
    A = np.column_stack([pts[:, 0], pts[:, 1], np.ones(len(pts))])
    b = -(pts[:, 0] ** 2 + pts[:, 1] ** 2)
    (D, E, F), *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = -D / 2, -E / 2
    r = math.sqrt(max(cx * cx + cy * cy - F, 0.0))
    # keep the fit only if the outline is really round (balls at the rim dent it a little)
    res = np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r)
    if np.median(res) > 0.02 * r or r < 0.1 * min(frame8.shape):
        return None
    return float(cx), float(cy), float(r + 0.5)  # the contour runs through the outermost inside pixels


def drum_mask(shape, drum) -> np.ndarray:
    """uint8 mask, 1 inside the drum circle."""
    h, w = shape
    yy, xx = np.ogrid[0:h, 0:w]
    return (((xx - drum[0]) ** 2 + (yy - drum[1]) ** 2) <= drum[2] ** 2).astype(np.uint8)


def hough_candidates(frame8, r_lo, r_hi, min_dist, param1=100, param2=12):
    """Circle candidates ``(n, 3)``: x_px, y_px, r_px from OpenCV's gradient Hough transform."""
    import cv2

    c = cv2.HoughCircles(frame8, cv2.HOUGH_GRADIENT, dp=1, minDist=min_dist, param1=param1,
                         param2=param2, minRadius=int(math.floor(r_lo)), maxRadius=int(math.ceil(r_hi)))
    if c is None:
        return np.zeros((0, 3))
    return c[0].astype(np.float64)


#: A ball is smaller than this fraction of the drum radius (the hub is not a ball).
_MAX_BALL_TO_DRUM = 0.15
#: A fit leaving more than this fraction of the pixels' spread unexplained found no ball.
_MAX_RMS_SPREAD = 0.35


class ChamberTracker:
    """Detect, refine and link many balls per frame; see the module notes.

    Parameters
    ----------
    bit_depth : int
    r_min_px, r_max_px : float
        Radius range for the first frame's search [px].
    r_px : float, optional
        Ball radius [px]; estimated from the first frame if None.  All balls
        are taken to have this radius in the image (orthographic view).
    refine : bool
        Fit the disk model (else the Hough centres are used).
    downscale : int
        Unused by the Hough stage (kept for a uniform interface).
    drum : "auto", None or (x_px, y_px, r_px)
        Interior of the drum; None: no mask.
    inner_frac : float, optional
        Inner edge of the fitted band (default 0.6).
    model : {"shaded", "flat"}
        Brightness model of the fit.
    max_gap : int
        Frames a track may be lost (occlusion) and keep its id.
    """

    def __init__(self, *, bit_depth=8, r_min_px=3.0, r_max_px=80.0, r_px=None, refine=True,
                 downscale=2, drum="auto", inner_frac=None, model="shaded", max_gap=6):
        self.bits = bit_depth
        self.scale = 1.0 / (2**bit_depth - 1)
        self.r_min = r_min_px
        self.r_max = r_max_px
        self.r = r_px
        self.refine = refine
        self.drum = drum
        self.mask = None
        self.inner_frac = 0.6 if inner_frac is None else inner_frac
        self.model = model
        self.max_gap = max_gap
        self.linker = None
        self.typical = None  # parameter vector of a typical ball (cold starts)
        self.rms_lim = None
        self._last_par = None

    # -- fitting --------------------------------------------------------------
    def _fit(self, frame, xy, init=None, fix=True, r_range=(0.85, 1.15)):
        cands = np.column_stack([xy[:, 0], xy[:, 1], np.full(len(xy), self.r), np.full(len(xy), 0.7)])
        if not self.refine:
            out = np.zeros((len(xy), N_FIT))
            out[:, :3] = cands[:, :3]
            return out, None
        if init is None and self.typical is not None:
            init = np.repeat(self.typical[None, :], len(xy), axis=0)
        return fit_disks(frame, cands, scale=self.scale, mask=self.mask, exclude_neighbours=True,
                         inner_frac=self.inner_frac, max_shift_px=0.6 * self.r, model=self.model,
                         r_range=r_range, fix_radius=fix, init=init, return_params=True, sweeps=1)

    def _good(self, out):
        """Fits that found a ball: converged, and explaining most of the pixels' spread."""
        good = out[:, 9] == OK
        if self.refine:
            good &= out[:, 6] < _MAX_RMS_SPREAD * out[:, 10]
        if self.rms_lim is not None:
            good &= out[:, 6] < self.rms_lim
        return good

    def _setup(self, frame, frame8):
        if isinstance(self.drum, str):
            self.drum = find_drum(frame8)
        if self.drum is not None:
            self.mask = drum_mask(frame8.shape, self.drum)
        # a strict circle search over the whole radius range finds the clearest balls;
        # small balls collect fewer votes, so the threshold is lowered until enough are found
        for strictness in (30, 22, 16, 12):
            c = hough_candidates(frame8, self.r_min, self.r_max, min_dist=max(6.0, 2.0 * self.r_min),
                                 param2=strictness)
            c = self._inside(c, c[:, 2] if len(c) else 0.0)
            if self.drum is not None and len(c):
                c = c[c[:, 2] < _MAX_BALL_TO_DRUM * self.drum[2]]  # not the hub or the drum itself
            if len(c) >= 5:
                break
        if len(c) == 0:
            raise ValueError("chamber mode: no balls found in the first frame; check --r-min-px/--r-max-px")
        # the balls are many circles of one size; other circles (hub, drum, junk) scatter:
        # take the radius with the most circles within 10 % of it
        rad = c[:, 2]
        votes = (np.abs(rad[:, None] - rad[None, :]) < 0.1 * rad[:, None]).sum(axis=1)
        r_mode = float(np.median(rad[np.abs(rad - rad[np.argmax(votes)]) < 0.1 * rad[np.argmax(votes)]]))
        r0 = r_mode if self.r is None else float(self.r)
        c = c[np.abs(c[:, 2] - r0) < 0.2 * r0]
        if self.r is None:
            self.r = r0
        if self.refine and len(c):
            # the circle transform's radii are coarse: fit the balls with a free radius
            # (edge width held to that of a sharp ball, so it cannot stand in for the
            # radius) and take the median; their parameters are the typical ball's
            cand = np.column_stack([c[:, :2], np.full(len(c), r0), np.full(len(c), 0.7)])
            out, par = fit_disks(frame, cand, scale=self.scale, mask=self.mask, inner_frac=self.inner_frac,
                                 max_shift_px=0.6 * r0, model=self.model, r_range=(0.75, 1.2),
                                 return_params=True, s_max_px=1.2)
            ok = out[:, 9] == OK
            if ok.sum() >= 1:
                if self.r == r0:
                    self.r = float(np.median(out[ok, 2]))
                self.typical = np.median(par[ok], axis=0)
                self.typical[2] = self.r
                self.rms_lim = 3.0 * float(np.median(out[ok, 6]))
        self.linker = Linker(gate_px=0.6 * self.r, gate_speed=0.5, max_gap=self.max_gap, gate_new_px=1.2 * self.r)

    def _inside(self, c, r):
        if self.drum is None or len(c) == 0:
            return c
        keep = np.hypot(c[:, 0] - self.drum[0], c[:, 1] - self.drum[1]) < self.drum[2] - 0.5 * r
        return c[keep]

    # -- per frame ------------------------------------------------------------
    def detect(self, frame: np.ndarray, frame8: np.ndarray, extra: np.ndarray | None = None,
               extra_params=None, young=None) -> np.ndarray:
        """Refined detections ``(n, 11)`` (rows as :data:`tracking.refine.FIT_COLUMNS`)."""
        r = self.r
        c = self._inside(hough_candidates(frame8, 0.8 * r, 1.2 * r, min_dist=1.1 * r), r)[:, :2]
        init = None
        if extra is not None and len(extra):
            keep = np.hypot(extra[:, 0] - self.drum[0], extra[:, 1] - self.drum[1]) < self.drum[2] - 0.5 * r \
                if self.drum is not None else np.ones(len(extra), bool)
            extra, extra_par = extra[keep], [p for p, k in zip(extra_params, keep) if k]
            if young is not None:
                young = young[keep]
            if len(c) and len(extra):
                d = np.hypot(extra[:, None, 0] - c[None, :, 0], extra[:, None, 1] - c[None, :, 1])
                if young is not None and young.any():
                    # a track seen once has no velocity: its "prediction" is where the ball
                    # was, up to a radius behind; the nearest circle is a better start
                    extra = extra.copy()
                    for k in np.nonzero(young)[0]:
                        j = int(np.argmin(d[k]))
                        if d[k, j] < 1.2 * r:
                            extra[k, :2] = c[j, :2]
                    d = np.hypot(extra[:, None, 0] - c[None, :, 0], extra[:, None, 1] - c[None, :, 1])
                # a circle where a track is expected: start from the prediction, which is
                # closer than the circle's centre, with that ball's own last fit
                near = d.min(axis=0) < 0.6 * r
                c = c[~near]
            c = np.vstack([extra[:, :2], c]) if len(c) else extra[:, :2]
            if self.refine and self.typical is not None:
                init = np.array([p if p is not None else self.typical for p in extra_par]
                                + [self.typical] * (len(c) - len(extra)))
        if len(c) == 0:
            return np.zeros((0, N_FIT))
        out, par = self._fit(frame, c, init=init)
        self._last_par = par
        good = self._good(out)
        out = out[good]
        self._last_par = None if par is None else par[good]
        keep = _merge_duplicates_idx(out, 0.5 * r)
        if self._last_par is not None:
            self._last_par = self._last_par[keep]
        return out[keep]

    def step(self, frame: np.ndarray, i: int) -> None:
        """Process frame ``i``: detect (circles plus predictions of the tracks), then link."""
        frame8 = to_uint8(frame, self.bits)
        if self.linker is None:
            self._setup(frame, frame8)
        lk = self.linker
        extra = np.array([t.predict(i, lk.accel) for t in lk.active]) if lk.active else None
        extra_params = [t.params if t.misses == 0 else None for t in lk.active]
        young = np.array([len(t.frames) < 2 for t in lk.active], bool) if lk.active else None
        det = self.detect(frame, frame8, extra, extra_params, young)
        before = {id(t): len(t.frames) for t in lk.active}
        lk.step(i, det[:, :3] if len(det) else np.zeros((0, 3)))
        # each track keeps the full parameters of the fit it took (warm start next frame)
        if self._last_par is not None and len(det):
            for t in lk.active:
                if t.frames[-1] == i and len(t.frames) > before.get(id(t), 0):
                    j = int(np.argmin(np.abs(det[:, 0] - t.x[-1]) + np.abs(det[:, 1] - t.y[-1])))
                    t.params = self._last_par[j]

    def tracks(self, min_length: int = 5):
        """Linked tracks with at least ``min_length`` detections."""
        if self.linker is None:
            return []
        return [t for t in self.linker.tracks() if len(t.frames) >= min_length]


def _merge_duplicates_idx(out: np.ndarray, tol: float) -> np.ndarray:
    """Indices keeping one fit per ball: of fits closer than ``tol`` the one with the lowest rms."""
    n = len(out)
    if n < 2:
        return np.arange(n)
    d = np.hypot(out[:, None, 0] - out[None, :, 0], out[:, None, 1] - out[None, :, 1])
    close = d < tol
    np.fill_diagonal(close, False)
    if not close.any():
        return np.arange(n)
    dropped = np.zeros(n, bool)
    for j in np.argsort(out[:, 6]):
        if not dropped[j]:
            dropped |= close[j]  # a better fit claims its ball; the others near it go
            dropped[j] = False
    return np.nonzero(~dropped)[0]


__all__ = ["ChamberTracker", "find_drum", "drum_mask", "hough_candidates"]
