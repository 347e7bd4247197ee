"""Chamber mode: many balls behind the transparent end wall, blades passing in front.

The first frame sets the scene up: the drum interior (the largest bright region,
its outline fitted by a circle) unless given as ``(x_px, y_px, r_px)``, the ball
radius from the circles of the gradient Hough transform unless given, and the
*typical ball*: the full disk model of :mod:`tracking.refine` (edge width,
shading, limb darkening) fitted to a few isolated balls, tabulated by
:mod:`tracking.chamber_fit`.  Then, per frame (the fast path, default):

1. every track's predicted centre starts a fit of the tabulated ball (gain,
   background and its gradient free; a few Gauss-Newton steps), with the
   pixels nearer another ball's centre than a radius left out, and
   Tukey-weighted refits where something the model cannot explain is in the
   band (a ball hidden behind, a blade edge);
2. the pixels no accepted fit claims are searched for further balls
   (:mod:`tracking.chamber_search`: gradient votes for centres one radius
   away), and those candidates fitted the same way (the first frame takes every
   Hough circle instead);
   the candidates' centres are first moved onto the ball by correlation with
   the typical ball's image (:mod:`tracking.chamber_snap`), and a fit of a
   candidate or of a track seen once (no velocity yet) that failed is tried
   once more from its start moved the same way;
3. fits that failed, explain the pixels poorly, have an implausible gain or
   too few pixels (a ball mostly hidden; a ball counts as its own the pixels
   of a neighbour's disc inside its own that it explains: it lies in front)
   are dropped, and so are fits without the highlight where the balls have
   one (:mod:`tracking.chamber_highlight`: shadows on the far wall);
   duplicates (two fits on one ball) are merged, and the rest linked by
   :class:`tracking.link.Linker` (optimal assignment with gating, gaps
   bridged for a few frames); before linking, where the balls are
   silhouettes (backlit), overlapping pairs are fitted as the union of two
   discs (:mod:`tracking.chamber_silhouette`), and the balls of heaps of three
   or more that no detection covers are added by fitting each heap as the
   union of its discs (:mod:`tracking.chamber_cluster`).

Where the model's table fits the first frame's balls poorly (ray-traced
steel: dark, a pin-point highlight, its shadow beside it), a table measured
on those balls replaces it (:mod:`tracking.chamber_learn`), with the side
where each ball's shadow falls left out of its fit.  With that table and a
highlight, the balls in heaps (their band lies on neighbours and shadows, so
the band fit fails and the vote search does not see them) are found by their
highlight instead (:mod:`tracking.chamber_front`), which then replaces the vote
search, and every centre is a weighted mean of the band fit's and the
highlight's.  The model's table gets the same highlight path where its balls
have a highlight (the own render's, shaded steel lit from the front): a ball in
front of one nearly hidden behind it is found by its whole highlight, where its
band, half on the other ball, fails.  The highlight's centroid is taken over a
window as wide as the clip's highlight.  A moving track is kept while it could be passing behind another
ball (two diameters at its speed).  Once tracked, the frames of a gap the linker
bridged are filled where the motion on both sides of it agrees on the path
(:mod:`tracking.chamber_gaps`).

A camera near the wall (a pinhole) shows the balls farther back smaller.  Where
the first frame's clearest balls differ in radius (and the model's table is
used), each ball has its own: a new ball's from the full disk model's fit with
the radius free, a track's the median of such fits now and then, and every
table fit, claim, search and reported ``r_px`` is the ball's own
(:mod:`tracking.chamber_radii`: the typical ball tabulated for a grid of radii).

``fast=False`` keeps the earlier path: Hough circles in every frame and the
full disk fit of every candidate (about ten times slower).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .detect import to_uint8
from .link import Linker
from .refine import N_FIT, OK, fit_disks


def find_drum(frame8: np.ndarray):
    """The drum's interior circle ``(x_px, y_px, r_px)`` in a uint8 frame, or None.

    The interior is the largest region brighter than Otsu's threshold (holes
    from the hub, blades and balls filled); its outline is fitted with a
    least-squares circle, refitted on the outline's points not inside it
    until they stay the same (balls at the rim dent the outline inwards).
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
    # balls at the rim (dark in a backlit view) dent the outline inwards, by up to a ball's
    # diameter: fit, then refit on the points not inside the circle (the rim itself), a few times
    keep = np.ones(len(pts), bool)
    for _ in range(_DRUM_ROUNDS):
        cx, cy, r = _kasa(pts[keep])
        res = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r
        new = res > -max(1.5, 0.005 * r)
        if new.sum() < 20 or np.array_equal(new, keep):
            break
        keep = new
    # keep the fit only if the rim is really round where it is not dented, and most of it is seen
    ang = np.arctan2(pts[keep, 1] - cy, pts[keep, 0] - cx)
    seen = np.unique(((ang + math.pi) / (2 * math.pi) * _DRUM_SECTORS).astype(int) % _DRUM_SECTORS).size
    if seen < _DRUM_MIN_RIM * _DRUM_SECTORS or np.median(np.abs(res[keep])) > 0.02 * r or r < 0.1 * min(frame8.shape):
        return None
    return float(cx), float(cy), float(r + 0.5)  # the contour runs through the outermost inside pixels


def _kasa(pts):
    """Least-squares circle ``(cx, cy, r)`` through points ``(n, 2)``: x^2 + y^2 + D x + E y + F = 0."""
    A = np.column_stack([pts[:, 0], pts[:, 1], np.ones(len(pts))])
    b = -(pts[:, 0] ** 2 + pts[:, 1] ** 2)
    (D, E, F), *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = -D / 2, -E / 2
    return cx, cy, math.sqrt(max(cx * cx + cy * cy - F, 0.0))


#: Refits of the drum's outline on the points not inside the last circle.
_DRUM_ROUNDS = 8
#: The drum is taken only if undented rim is seen in at least this fraction of
#: ``_DRUM_SECTORS`` equal sectors round the centre (a third: a blade in front and its
#: shadow can darken half of the rim in a front-lit view; a third of the rim's arc, round
#: to a pixel, still fixes the circle to a fraction of a pixel).
_DRUM_MIN_RIM = 1.0 / 3.0
_DRUM_SECTORS = 72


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
#: Balls fitted in full (free radius, all shading parameters) to find the typical ball.
_N_TYPICAL = 16
#: ... fitted again from their median radius where that is further than this fraction from the
#: circles' radius they started at: an own render at noise 0.03 of full scale (synthetic seed 2)
#: had circles of 18.5 px round balls of 14.5 px, and the median of the first fits was 14.97 px
#: (the model's table then passed none of the balls); on the benchmark clips the two differ by
#: 0.1-2.6 %.
_R_REFIT = 0.05
#: Gains (relative to the typical ball) a fast fit of a ball may end with.
_GAIN_RANGE = (0.4, 2.5)
#: A fast fit needs at least this fraction of a free ball's band pixels (after exclusions and
#: weights): a ball mostly hidden behind others is not reported (its few pixels give a poor
#: centre, and its detection is easily taken for the ball in front)
_MIN_PIX_FRAC = 0.4
#: ... counting as its own the pixels a neighbour claims inside its disc (less this margin
#: [px], its blurred edge) where the fit predicts them to within this many times the noise:
#: a ball in front of another shows itself there (:func:`tracking.chamber_fit._front_pixels`)
_FRONT_IN = 1.0
_FRONT_K = 2.5
#: Shadows: where the clearest balls' highlight signature (:mod:`tracking.chamber_highlight`)
#: is at least this fraction of their fitted level's magnitude, the balls have a highlight ...
_HL_ACTIVE = 0.3
#: ... and a fit needs this fraction of their median signature (a shadow on the far wall is
#: a dark disc like the ball, with nothing in its middle)
_HL_FRAC = 0.4
#: The learned table needs this many balls in the first frame, and is taken if this many times
#: as many of its candidates pass with it as with the model's.
_LEARN_MIN = 20
_LEARN_GAIN = 1.25
#: ... and tried only if the model's table passes fewer than this share of the balls learned from.
#: The share of the first frame's balls (plausible gain and pixels, highlight where the balls have
#: one) whose model fit also passes the residual test falls into two groups: ray-traced front-lit
#: steel 0.01-0.30 (POV-Ray seeds 7, 101-114), the own render and backlit silhouettes 0.54-0.79
#: (own render of the seed-7 run 0.60-0.75 over 8 and 12 bits, noise 0.008 and 0.03, motion blur,
#: mp4, roll; backlit seeds 7, 101-111).  Within the second group the share moves with the noise
#: and the quantization by a tenth (8-bit own render 0.701, the same scene at 12 bits 0.688): the
#: threshold lies between the groups, not inside one (at 0.7 the 12-bit and the noisier own
#: renders took the learned table and the highlight path: centre rms 0.57 / 0.68 px against
#: 0.17 / 0.16 px with the model's table; backlit seed 111 recall 0.895 against 0.977).
_LEARN_SKIP = 0.42
#: With the learned table a fit may leave up to this many times the learning balls' median
#: share of the pixels' spread (and at least ``_MAX_RMS_SPREAD``).
_RMS_SPREAD_K = 1.6
#: Rounds of learning and fitting the learning balls with what was learned.
_LEARN_ROUNDS = 2
#: With the learned table, a fit's highlight must be within this distance [px] of where the
#: learning balls have it from their centres.
_HL_TOL_PX = 1.0
#: The highlight's centroid is taken in a square of this half width [px] round its brightest
#: sample, or of the radius of the clip's highlight (:func:`tracking.chamber_highlight.spot_radius`,
#: rounded) where that is larger: a broad or clipped highlight is a plateau whose brightest sample
#: may be anywhere on it (own render, seed 7, isolated balls: centroid 0.72 px rms off the true
#: centre plus the offset with half width 2, 0.24 with 4, the radius there being 3.6 px; POV-Ray's
#: pin-point highlights have 1.5-1.6 px and keep 2).
_HL_REACH_MIN = 2
#: Where the highlight is broader than that (:meth:`ChamberTracker._alone_tests`), a ball shown
#: by its highlight alone needs no ball found by its band fit within this many radii (a ball a
#: radius behind another is 61 % visible; the broad highlight of one further behind sticks out
#: beside the one in front) and its spot at least this share of the clip's (a spot cut by a ball
#: in front puts the centre 1-3 px off).  Own render, seed 7, 40 frames, with the model's table's
#: highlight path: rms 0.44 -> 0.25 px, recall 0.992 -> 0.984; the lanes clip chamber_150_60_5
#: 0.58 -> 0 switches per 100 (1.2 radii or a share of 0.6 or 0.8: within 0.01 of recall and
#: 0.05 px on the five seeds looked at).
_HL_ALONE_R = 1.0
_HL_WHOLE = 0.7
#: ... or, cut to at least this share of it, is taken as cut by a ball in front, centred where the
#: whole spot would be (:func:`tracking.chamber_front.cut_centres`: the side it is cut on is the
#: one whose model of the cut disc matches the spot's samples best, the ball dropped where the
#: other side's matches almost as well).  Own render, 40 frames, seeds 7/101/102/106/108: recall
#: 0.984/0.981/0.967/0.971/0.968 -> 0.985/0.977/0.976/0.975/0.971, rms 0.25/0.27/0.23/0.23/0.25 ->
#: 0.26/0.27/0.28/0.25/0.24 px (the cut spots' centres without the side: 1.6 px median off, with
#: it 0.5; taking the spots uncorrected instead: rms 0.45-0.48 px).
_HL_CUT_MIN = 0.4
#: A moving ball may be lost (behind another) for as long as it takes to travel this many
#: diameters at its speed (:class:`tracking.link.Linker`'s ``pass_px``).
_PASS_DIAMETERS = 2.0
#: In a silhouette (backlit) view a track seen once may miss this many frames (then it ends; a
#: new track starts where its ball is found again): :class:`tracking.link.Linker`'s ``young_max_gap``.
#: POV-Ray backlit seed 7 / dev seeds 101, 102 (40 frames): identity switches per 100 0.410 / 0.790
#: / 1.007 -> 0.337 / 0.788 / 0.797, recall and precision up on all three; not in the front-lit
#: view, where it cost one switch and 0.2 % of recall.
_YOUNG_GAP_SILHOUETTE = 1
#: In a silhouette view a track's velocity is fitted to its last this many detections
#: (:class:`tracking.link.Linker`'s ``fit_points``; 2 elsewhere, where a fit over more raised
#: the switches of the front-lit clip and of the own render in a replay of their detections).
_FIT_POINTS_SILHOUETTE = 4
#: Front-lit balls found by their highlight (:mod:`tracking.chamber_front`): the offsets of the
#: highlight and of the band fit from the outline's centre are pooled over this many isolated balls.
_FRONT_POOL = 150
#: ... taken from every this many-th frame only: in consecutive frames they are the same few
#: balls (each with its own highlight scatter), so the pool would hold a few tens of balls,
#: whose median offset is off by several hundredths of a pixel (which every centre inherits).
_FRONT_POOL_EVERY = 5
#: Front-lit: a dimmed highlight's offset (a ball in shadow, :func:`tracking.chamber_front.dim_balls`)
#: is learned from this many band fits that passed without their highlight, pooled over the frames,
#: each with its highlight centroid within this many radii of the outline's centre.
_DIM_POOL = 200
_DIM_OFF_R = 0.3
#: ... fitted again each time the pool has grown by this factor (and once full).
_DIM_REFIT = 1.5
#: Rough starts are moved onto the ball by correlation with the typical ball
#: (:mod:`tracking.chamber_snap`) within this reach [radii]: a track seen once (no
#: velocity) or a new candidate whose fit failed, and every new candidate before its fit ...
_SNAP_YOUNG = 0.7
_SNAP_NEW = 0.45
#: ... and only where the correlation peak is at least this high (a clear ball).
_SNAP_MIN_SCORE = 0.7
#: A new ball's fitted background may differ from the median of the other balls' by this
#: many of their (normal-equivalent) median absolute deviations, and at least by this
#: fraction of the typical ball's contrast (its largest departure from the background).
_BG_MADS = 6.0
_BG_TOL_FRAC = 0.4

#: Balls of different image radii (a camera near the wall, :mod:`tracking.chamber_radii`): taken
#: where the free-radius fits of the first frame's clearest balls scatter by more than this share
#: of their median (normal-equivalent median absolute deviation; orthographic views 0.1-0.2 %,
#: a pinhole 0.6 m or 0.3 m from the wall 6 % or 10 %) and the model's table is used (a learned
#: table's free-radius fits scatter for the model's misfit, not for the balls' sizes) ...
_MULTI_R_MAD = 0.02
#: ... with tables for the radii from this to this fraction of the largest of those balls' radii.
_MULTI_R_RANGE = (0.55, 1.1)
#: A ball's radius is that of the full disk model's fit with the radius free: a new ball's
#: within this range of the clip's radius, then within the second of where it ended (a tracked
#: ball's within the second of its radius) ...
_MULTI_R_NEW = (0.6, 1.25)
_MULTI_R_TRACK = (0.85, 1.15)
#: ... such a fit is a sample of the ball's radius only if its residual is below this many times
#: the median of the first frame's clearest balls: a ball in front of one mostly hidden right
#: behind it (whose crescent shows) is fitted larger.  In the render at 0.6 m, fits within 0.3 px
#: of the true radius had a median residual of 0.012 (90 % below 0.024), those further off 0.027
#: (90 % above 0.017), and the first frame's clearest balls 0.017 ...
_MULTI_CLEAN = 1.0
#: ... and a track's radius is the median of its samples: one taken in every frame until it has
#: this many, then every this many-th frame (staggered by the track's id).
_MULTI_R_FEW = 4
_MULTI_R_EVERY = 5
#: New balls are searched for at radii this ratio apart over the tracked balls' range.
_MULTI_VOTE_RATIO = 1.12
#: A fit may leave this share of the pixels' spread: the balls far from the camera are
#: shaded otherwise than the typical ball (their residual is up to twice its; in the render at
#: 0.6 m, 23 of the first frame's 31 clear balls under 12.5 px had 0.36-0.48 with their centres
#: 0.01-0.13 px off).
_MULTI_RMS_SPREAD = 0.5


#: :meth:`ChamberTracker.tracks`: a track cut short by the clip's end (begun fewer than
#: ``min_length`` frames before the last, found in every frame since) is kept from this many
#: detections on.  POV front-lit dev seed 102 (40 frames): 14 of 135 misses were balls found
#: again in the last four frames.
_TAIL_MIN = 2


def _radii_after(xy, before_xy, radii, samples, r_default, reach_px):
    """Radii and free-radius samples of the detections ``xy`` that replaced ``before_xy``.

    The pair and cluster fits of silhouettes split, move and add detections; each keeps the
    radius of the detection it was (the nearest within ``reach_px``), a new one the clip's
    radius ``r_default``, and only an unmoved one its sample (NaN otherwise).
    """
    out_r = np.full(len(xy), float(r_default))
    out_s = np.full(len(xy), np.nan)
    if len(xy) and len(before_xy):
        d = np.hypot(xy[:, None, 0] - before_xy[None, :, 0], xy[:, None, 1] - before_xy[None, :, 1])
        j = np.argmin(d, axis=1)
        near = d[np.arange(len(xy)), j] < reach_px
        out_r[near] = radii[j[near]]
        same = d[np.arange(len(xy)), j] == 0.0
        out_s[same] = samples[j[same]]
    return out_r, out_s


class ChamberTracker:
    """Detect, refine and link many balls per frame; see the module notes.

    Parameters
    ----------
    bit_depth : int
    r_min_px, r_max_px : float
        Radius range for the first frame's search [px].
    r_px : float, optional
        Ball radius [px]; estimated from the first frame if None.  All balls
        are taken to have this radius in the image (orthographic view) unless
        the first frame's clearest balls differ in radius (a camera near the
        wall): then each ball is fitted with its own (:mod:`tracking.chamber_radii`).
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
    pass_gap : bool
        Also keep a moving track while it could be passing behind another ball
        (a diameter at its speed; :class:`tracking.link.Linker`'s ``pass_px``).
    fast : bool
        After the first frame, fit the tabulated typical ball
        (:mod:`tracking.chamber_fit`) started at each track's prediction and
        search only the unclaimed pixels for new balls
        (:mod:`tracking.chamber_search`); else every frame gets the circle
        search and the full disk fit.  Needs ``refine``.
    subsample : int
        Fast path: the fits use every ``subsample``-th pixel of a ball's band
        (2 halves the cost; the centre error is set by the model, a few
        hundredths of a pixel, more than by the noise).
    robust : bool
        Fast path: Tukey-weighted refits where the residuals show something
        the model cannot explain (a ball hidden behind, a blade edge).
    snap : bool
        Fast path: new candidates start where the typical ball's image
        correlates best nearby (:mod:`tracking.chamber_snap`), and a failed
        fit of one or of a track seen once is tried again from such a start.
    learn : bool
        Fast path: in the first frame, try the table measured on the balls
        found (:mod:`tracking.chamber_learn`) and keep it if it fits clearly
        more of them than the model's.
    pairs : bool
        Fast path, silhouettes (backlit balls) only: overlapping pairs are
        fitted as the union of two discs (:mod:`tracking.chamber_silhouette`).
    clusters : bool
        Fast path, silhouettes only, after the pairs: the dark patches no
        detection covers seed further balls, fitted jointly with the
        detections they overlap as the union of their discs
        (:mod:`tracking.chamber_cluster`: heaps of three or more balls).
    blades : bool
        Fast path, silhouettes only: a tracked ball's fit that fails only
        because a blade lies behind part of its band is kept where its middle
        is as dark as a ball's (:mod:`tracking.chamber_blade`).
    fill_gaps : bool
        :meth:`tracks` fills the frames of a gap the linker bridged (a ball
        passing behind or in front of another, in a heap, behind a blade) with
        the path its motion on both sides agrees on (:mod:`tracking.chamber_gaps`);
        those rows are not detections of that frame.
    dim_highlights : bool or None
        Front-lit: also take the balls shown by a dimmed highlight alone (balls
        in another's shadow, :func:`tracking.chamber_front.dim_balls`).  Their
        centres are 1-1.5 px off (the shadow cuts the highlight), so recall
        rises and the centre RMS with it; off unless asked for (None: the class
        attribute ``dim_highlights``, False).
    """

    #: The default of the ``dim_highlights`` argument.
    dim_highlights = False

    def __init__(self, *, bit_depth=8, r_min_px=3.0, r_max_px=80.0, r_px=None, refine=True,
                 downscale=2, drum="auto", inner_frac=None, model="shaded", max_gap=6, fast=True,
                 subsample=2, robust=True, snap=True, learn=True, pass_gap=True, pairs=True,
                 clusters=True, blades=True, fill_gaps=True, dim_highlights=None):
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
        self.fast = bool(fast) and bool(refine)
        self.subsample = int(subsample)
        self.robust = bool(robust)
        self.template = None
        self.fast_rms_lim = None
        self._cold = None  # linear parameters (bg, gain, bx, by) a new ball's fit starts from
        self._scratch = None
        self._scratch2 = None
        self.noise = 0.0
        self._outer = 2.5
        self._search_offset = np.zeros(2)
        self._search_ref = None  # the first frame and its centres, until the search's offset is measured
        self._band_pix = 0.0
        self._contrast = 0.0
        self.snap = bool(snap)
        self._timg = None
        self._rms_spread = _MAX_RMS_SPREAD  # a fast fit must leave less than this share of the spread
        self._arc = None  # the side of the balls where shadows fall, left out of the fits
        self.learn = bool(learn)
        self.pass_gap = bool(pass_gap)
        self.learned = None  # the learned profile, if the tracker uses it
        self._hl_off = None  # the highlight's offset from a ball's centre [px], where it is used
        self._hl_reach = _HL_REACH_MIN  # half width [px] of the square the highlight's centroid is taken in
        self._hl_area = None  # the highlight's spot [px^2] (chamber_highlight.spot_radius)
        self._hl_min = None  # smallest highlight signature of a ball (None: the balls have none)
        self._front = None  # highlight and ring levels of the clip's balls (chamber_front), False: none
        self.pairs = bool(pairs)
        self._pairs = None  # silhouettes: overlapping pairs fitted jointly (decided in the first frame)
        self.pair_log = None  # a list: each pair tried is appended (diagnostics)
        self.clusters = bool(clusters)
        self.cluster_log = None  # a list: each cluster seed tried is appended (diagnostics)
        self.blades = bool(blades)
        self.fill_gaps = bool(fill_gaps)
        if dim_highlights is not None:
            self.dim_highlights = bool(dim_highlights)
        self._last_frame = None  # the last frame stepped (tracks)
        self._setup_radii = np.zeros(0)  # the free-radius fits of the first frame's clearest balls
        self._setup_rms = np.inf  # ... their median residual
        self.radius_tables = None  # balls of different radii: their tables (chamber_radii.RadiusTables)
        self._r_samples = {}  # ... and each track's free-radius samples [px], by its id
        self._r_median = {}  # ... and their medians [px] (dropped when a sample is added)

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
        import cv2

        if isinstance(self.drum, str):
            self.drum = find_drum(frame8)
        if self.drum is not None:
            self.mask = drum_mask(frame8.shape, self.drum)
        # a strict circle search over the whole radius range finds the clearest balls;
        # small balls collect fewer votes, so the threshold is lowered until enough are found.
        # The search over all radii is costly: it is tried on a half-size copy first (a few
        # clear balls are all the radius estimate needs), then at full size
        small = cv2.resize(frame8, (frame8.shape[1] // 2, frame8.shape[0] // 2), interpolation=cv2.INTER_AREA)
        c = np.zeros((0, 3))
        for f, img, enough in ((2, small, 8), (1, frame8, 5)):
            for strictness in (30, 22, 16, 12):
                c = hough_candidates(img, max(self.r_min / f, 2.0), self.r_max / f,
                                     min_dist=max(6.0, 2.0 * self.r_min) / f, param2=strictness)
                if f > 1 and len(c):
                    c[:, :2] = (c[:, :2] + 0.5) * f - 0.5
                    c[:, 2] *= f
                c = self._inside(c, c[:, 2] if len(c) else 0.0)
                if self.drum is not None and len(c):
                    c = c[c[:, 2] < _MAX_BALL_TO_DRUM * self.drum[2]]  # not the hub or the drum itself
                if len(c) >= enough:
                    break
            if len(c) >= enough:
                break
        if len(c) == 0:
            raise ValueError("chamber mode: no balls found in the first frame; check --r-min-px/--r-max-px")
        # the balls are many circles of one size; other circles (hub, drum, junk) scatter:
        # take the radius with the most circles within 10 % of it
        rad = c[:, 2]
        votes = (np.abs(rad[:, None] - rad[None, :]) < 0.1 * rad[:, None]).sum(axis=1)
        r_mode = float(np.median(rad[np.abs(rad - rad[np.argmax(votes)]) < 0.1 * rad[np.argmax(votes)]]))
        given = self.r is not None  # a radius given by the caller is kept
        r0 = float(self.r) if given else r_mode
        c = c[np.abs(c[:, 2] - r0) < 0.2 * r0]
        self.r = r0
        if self.refine and len(c):
            # the circle transform's radii are coarse: fit the balls with a free radius
            # (edge width held to that of a sharp ball, so it cannot stand in for the
            # radius) and take the median; their parameters are the typical ball's.  The
            # median needs a few dozen balls, the most isolated ones (no neighbour in the band)
            if len(c) > _N_TYPICAL:
                d = np.hypot(c[:, None, 0] - c[None, :, 0], c[:, None, 1] - c[None, :, 1])
                np.fill_diagonal(d, np.inf)
                c = c[np.argsort(-d.min(axis=1))[:_N_TYPICAL]]
            cand = np.column_stack([c[:, :2], np.full(len(c), r0), np.full(len(c), 0.7)])
            out, par = fit_disks(frame, cand, scale=self.scale, mask=self.mask, inner_frac=self.inner_frac,
                                 max_shift_px=0.6 * r0, model=self.model, r_range=(0.75, 1.2),
                                 return_params=True, s_max_px=1.2)
            ok = out[:, 9] == OK
            if ok.sum() >= 1 and not given:
                r_fit = float(np.median(out[ok, 2]))
                if abs(r_fit - r0) > _R_REFIT * r_fit:
                    # the circles' radius was far off (noise): fits started there end anywhere between
                    # it and the balls' radius, so their median is off too; fitted again from it
                    cand[ok, :2] = out[ok, :2]
                    cand[:, 2] = r_fit
                    out, par = fit_disks(frame, cand, scale=self.scale, mask=self.mask, inner_frac=self.inner_frac,
                                         max_shift_px=0.6 * r_fit, model=self.model, r_range=(0.75, 1.2),
                                         return_params=True, s_max_px=1.2)
                    ok = out[:, 9] == OK
                    r0 = r_fit
            if ok.sum() >= 1:
                ok = self._learn_highlight(frame, out, ok, r0)
                self._setup_radii = out[ok, 2].copy()
                self._setup_rms = float(np.median(out[ok, 6]))
                if not given:
                    self.r = float(np.median(out[ok, 2]))
                self.typical = np.median(par[ok], axis=0)
                self.typical[2] = self.r
                self.rms_lim = 3.0 * float(np.median(out[ok, 6]))
        self.linker = Linker(gate_px=0.6 * self.r, gate_speed=0.5, max_gap=self.max_gap, gate_new_px=1.2 * self.r,
                             pass_px=_PASS_DIAMETERS * 2.0 * self.r if self.pass_gap else None)
        if self.fast and self.typical is not None:
            from .chamber_fit import build_template

            self.template = build_template(self.typical, shaded=self.model == "shaded")
            self._cold = np.array([self.typical[4], 1.0, 0.0, 0.0])
            self._outer = 1.5 + 2.0 * float(self.typical[3])  # beyond the blurred edge
            self._contrast = float(np.abs(self.template[0][..., 0]).max())
            self._band_pix = math.pi * ((self.r + self._outer) ** 2 - (self.inner_frac * self.r) ** 2)
            if self.snap:
                from .chamber_snap import template_image

                self._timg = template_image(self.template, self.r, self._outer)
        else:
            self.fast = False

    def _learn_highlight(self, frame, out, ok, r0):
        """Whether the typical ball has a highlight (then fits without one are shadows): ``ok`` less those.

        The clearest balls' median signature (:mod:`tracking.chamber_highlight`)
        against the magnitude of their fitted level: if it is at least
        ``_HL_ACTIVE`` of it, a fit needs ``_HL_FRAC`` of the median signature
        from now on, and the typical ball is taken from those balls alone.
        """
        from .chamber_highlight import highlight_signature, spot_radius

        z = highlight_signature(frame, out[ok, :2], r0, scale=self.scale)
        ref = float(np.nanmedian(z)) if np.isfinite(z).any() else 0.0
        level = abs(float(np.median(out[ok, 5])))
        if not ref > _HL_ACTIVE * level:
            return ok
        self._hl_min = _HL_FRAC * ref
        lit = ok.copy()
        lit[np.nonzero(ok)[0]] = z >= self._hl_min
        lit = lit if lit.any() else ok
        # how wide the highlight is: its centroid is taken over the whole spot
        rho = spot_radius(frame, out[lit, :2], r0, scale=self.scale)
        if np.isfinite(rho):
            self._hl_reach = max(_HL_REACH_MIN, int(round(rho)))
            self._hl_area = math.pi * rho * rho
        return lit

    def _highlight_agrees(self, frame, xy, good, starts=None, out=None, others=None):
        """``good`` less the fits whose highlight is not where it is on a ball (a fit slid onto a shadow).

        With ``starts`` and ``out`` (the fits, ``xy`` their centres), such a fit
        is first tried again from where the highlight puts the centre; one that
        then agrees replaces its row of ``out`` and its start (in place).
        """
        if self._hl_off is None or not good.any():
            return good
        good = good.copy()
        idx = np.nonzero(good)[0]
        hc = self._centroids(frame, xy[idx])
        bad = ~(np.hypot(*(hc - xy[idx] - self._hl_off).T) <= _HL_TOL_PX)
        good[idx[bad]] = False
        if out is None or not bad.any():
            return good
        fine = np.isfinite(hc[bad]).all(axis=1)
        idx, centre = idx[bad][fine], hc[bad][fine] - self._hl_off
        if len(idx) == 0:
            return good
        st = starts[idx].copy()
        st[:, :2] = centre
        st[:, 2:] = self._cold
        oth = out[good, :2] if others is None else np.vstack([others, out[good, :2]])
        again = self._fit_fast(frame, st, others=oth)
        ok = self._good_fast(again)
        hc2 = self._centroids(frame, again[:, :2])
        ok &= np.hypot(*(hc2 - again[:, :2] - self._hl_off).T) <= _HL_TOL_PX
        out[idx[ok]] = again[ok]
        starts[idx[ok]] = st[ok]
        good[idx[ok]] = True
        return good

    def _centroids(self, frame, xy):
        """:func:`tracking.chamber_highlight.highlight_centroid` of the centres ``xy`` (n, 2) in this frame.

        A frame asks for the centroid at the same centre several times (the
        highlight test of a fit, the pooled offsets, the combined centres):
        each centre's is computed once per frame (``_hc_memo``, emptied by
        :meth:`step`) and looked up after.
        """
        from .chamber_highlight import highlight_centroid

        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        want, out, hit = self._memo_get(xy)
        todo = ~hit
        if todo.any():
            hc = highlight_centroid(frame, xy[todo], self.r, scale=self.scale, reach_px=self._hl_reach)
            out[todo] = hc
            self._memo_put(want[todo], hc)
        return out

    def _memo_get(self, xy):
        """The centres ``xy`` as complex keys, the memo's centroids of them and which it holds."""
        if self._hc_memo is None or self._hc_memo[0] != self.r:
            self._hc_memo = (self.r, np.zeros(0, np.complex128), np.zeros((0, 2)))
        _, keys, vals = self._hc_memo
        # each centre as one complex number (both coordinates exactly), looked up in the sorted keys
        want = np.empty(len(xy), np.complex128)
        want.real = xy[:, 0]
        want.imag = xy[:, 1]
        out = np.empty((len(xy), 2))
        if len(keys) == 0:
            return want, out, np.zeros(len(xy), bool)
        at = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
        hit = keys[at] == want
        out[hit] = vals[at[hit]]
        return want, out, hit

    def _memo_put(self, want, hc):
        r, keys, vals = self._hc_memo
        keys = np.concatenate([keys, want])
        vals = np.vstack([vals, hc])
        order = np.argsort(keys, kind="stable")
        self._hc_memo = (r, keys[order], vals[order])

    def _lit(self, frame, xy, good, starts=None, out=None, others=None):
        """``good`` less the fits without the typical ball's highlight (shadows), where it has one."""
        if self._hl_min is None or not good.any():
            return good
        from .chamber_highlight import highlight_signature

        good = good.copy()
        idx = np.nonzero(good)[0]
        if self._hl_off is None:
            z = highlight_signature(frame, xy[idx], self.r, scale=self.scale)
        else:
            # the highlight test of the fits that pass will want their centroids: from the same scan
            from .chamber_highlight import highlight_signature_centroid

            pts = np.asarray(xy[idx], np.float64).reshape(-1, 2)
            want, _, hit = self._memo_get(pts)
            z, hc = highlight_signature_centroid(frame, pts, self.r, scale=self.scale, reach_px=self._hl_reach)
            if (~hit).any():
                self._memo_put(want[~hit], hc[~hit])
        good[idx[~(z >= self._hl_min)]] = False
        return self._highlight_agrees(frame, xy, good, starts, out, others)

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
        self._hc_memo = None  # highlight centroids of this frame (_centroids)
        self._last_frame = i
        if self.linker is None:
            self._setup(frame, frame8)
        lk = self.linker
        if self.fast:
            self._step_fast(frame, frame8, i)
            return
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

    # -- fast path ------------------------------------------------------------
    def _fit_fast(self, frame, starts, others=None, cold=True, front=True, radii=None, others_r=None):
        """:func:`tracking.chamber_fit.fit_balls` of ``starts``; with balls of different radii
        (``radius_tables``), each start fitted with the table of the grid radius nearest its
        ``radii`` entry, and the ``others`` claiming discs of their ``others_r``."""
        from .chamber_fit import fit_balls

        if self._scratch is None or self._scratch.shape != frame.shape:
            self._scratch = np.empty(frame.shape, np.uint8)
            self._scratch2 = np.empty(frame.shape, np.uint8)
        template, kw = self.template, {}
        if self.radius_tables is not None and radii is not None:
            k = self.radius_tables.index(radii)
            template = self.radius_tables.template(k)
            kw = dict(radii=self.radius_tables.radii[k], table_index=k, others_r=others_r)
        return fit_balls(frame, starts, template, **kw, r_px=self.r, scale=self.scale, mask=self.mask,
                         inner_frac=self.inner_frac, outer_px=self._outer, noise=self.noise, others=others, cold=cold,
                         subsample=self.subsample, robust=self.robust, front_k=_FRONT_K if front else 0.0,
                         front_in_px=_FRONT_IN, front_only_others=others is not None,
                         front_need_px=_MIN_PIX_FRAC * self._band_pix, shadow_arc=self._arc,
                         shadow_local=True, shadow_thr=0.5 * self._contrast,
                         scratch=self._scratch,
                         scratch2=self._scratch2)

    def _good_fast(self, out, radii=None):
        """Fits that found a ball: converged, a plausible gain, most of the pixels' spread explained.

        ``radii`` (n,): the balls' radii [px] where they differ (the share of a band's pixels
        a fit needs is of its own ball's band).
        """
        from .chamber_fit import COL, OK as FAST_OK

        band = self._band_pix
        if self.radius_tables is not None and radii is not None:
            r = self.radius_tables.radii[self.radius_tables.index(radii)]
            band = math.pi * ((r + self._outer) ** 2 - (self.inner_frac * r) ** 2)
        good = (out[:, COL["status"]] == FAST_OK) & (out[:, COL["gain"]] > _GAIN_RANGE[0]) \
            & (out[:, COL["gain"]] < _GAIN_RANGE[1]) \
            & (out[:, COL["rms"]] < self._rms_spread * out[:, COL["spread"]]) \
            & (out[:, COL["n_pix"]] + out[:, COL["n_front"]] > _MIN_PIX_FRAC * band)
        if self.fast_rms_lim is not None:
            good &= out[:, COL["rms"]] < self.fast_rms_lim
        return good

    def _step_fast(self, frame, frame8, i):
        """One frame of the fast path: fits from the predictions, a search of the rest, linking."""
        from .chamber_fit import COL
        from .chamber_search import search_unclaimed

        lk = self.linker
        r = self.r
        act = lk.active
        cols = [COL["x_px"], COL["y_px"], COL["bg"], COL["gain"], COL["bx"], COL["by"]]
        found = np.zeros((0, len(cols)))
        rms = np.zeros(0)
        multi = self.radius_tables is not None  # balls of different radii: each its own (frad)
        frad = np.zeros(0)
        fsamp = np.zeros(0)  # ... and the new free-radius samples of them (NaN: none)
        motion = lk.motion(i) if act else None
        unlit = np.zeros((0, 1))  # front-lit: the tracks' fits refused for their highlight alone
        if act:
            starts = np.empty((len(act), 6))
            starts[:, :2] = motion[0]
            cold = motion[3] | (motion[2] > 1)  # without a velocity, or after a gap, the prediction is rough
            # each track's levels from its last fit (warm start), else the typical ball's
            warm = [t.params is not None and len(t.params) == 4 for t in act]
            starts[:, 2:] = [t.params if w else self._cold for t, w in zip(act, warm)]
            cold |= ~np.array(warm, bool)
            inside = self._inside_idx(starts, r)
            starts, cold = starts[inside], cold[inside]
            young = motion[3][inside]
            trad = np.array([self._track_radius(t) for t in act])[inside] if multi else None
            out = self._fit_fast(frame, starts, cold=cold, radii=trad)
            good = self._good_fast(out, trad)
            if self._pairs and self.blades:
                # silhouettes: a tracked ball in front of a blade (its band half on the blade)
                from .chamber_blade import on_blade

                good |= on_blade(out, starts, centre_level=self._centre_level, background=float(self._cold[0]),
                                 rms_lim=self.fast_rms_lim, band_pix=self._band_pix, r_px=r,
                                 gain_max=_GAIN_RANGE[1], noise=self.noise) \
                    & ~motion[3][inside]
            if self._timg is not None:
                # seen once: the ball moved up to about half a radius from where it was
                good = self._retry(frame, starts, out, good, young, _SNAP_YOUNG * r, out[good][:, :2], trad,
                                   None if trad is None else trad[good])
            if multi:
                trad, tsamp = self._update_radii(frame, i, out, good, trad, np.array([act[j].pid for j in inside]))
            passed = good
            good = self._lit(frame, out[:, :2], good, starts, out)
            if self._front:
                # front-lit: fits refused for their highlight alone, kept if no other finds the ball
                unlit = out[passed & ~good]
            found = out[good][:, cols]
            rms = out[good, COL["rms"]]
            if multi:
                frad, fsamp = trad[good], tsamp[good]
        if self.fast_rms_lim is None:
            # the first frame: every circle is a candidate
            cand = hough_candidates(frame8, 0.8 * r, 1.2 * r, min_dist=1.1 * r)
        elif self._front:
            cand = np.zeros((0, 3))  # the highlights show the new balls (_front_balls)
        else:
            if self._search_ref is not None:
                # the first frame's vote peaks against its fitted centres (_calibrate_search), measured
                # where first needed: a front-lit clip finds its new balls by the highlights instead
                self._search_offset = self._calibrate_search(*self._search_ref)
                self._search_ref = None
            if multi and len(frad):
                cand = self._search_radii(frame8, found[:, :2], frad)
            else:
                cand = search_unclaimed(frame8, r, found[:, :2], mask=self.mask)
            cand[:, :2] += self._search_offset
        if len(cand):
            cand = cand[self._inside_idx(cand, r)]
        if len(cand):
            starts = np.column_stack([cand[:, :2], np.repeat(self._cold[None, :], len(cand), axis=0)])
            if self._timg is not None:
                # the circles' and the vote peaks' centres can be a third of a radius off
                # (compressed frames): move them onto the ball first
                from .chamber_snap import snap_starts

                starts[:, :2], score = snap_starts(frame, starts[:, :2], self._timg, _SNAP_NEW * r, mask=self.mask,
                                                   min_score=_SNAP_MIN_SCORE)
            crad = None
            if multi:
                # each candidate's radius from the full model's fit, then the fit with its table
                out, crad, csamp = self._new_radii(frame, starts, found[:, :2], frad)
            else:
                out = self._fit_fast(frame, starts, others=found[:, :2])
            good = self._good_fast(out, crad)
            if self._timg is not None:
                # failed: once more from where the correlation peaks near the fit's start.  A start
                # whose correlation showed no clear ball was not moved, so its second correlation
                # (same start, reach and frame) would show none again: only the others are retried
                good = self._retry(frame, starts, out, good, score >= _SNAP_MIN_SCORE, _SNAP_NEW * r,
                                   np.vstack([found[:, :2], out[good][:, :2]]), crad,
                                   None if crad is None else np.concatenate([frad, crad[good]]))
            good &= self._usual_background(out[:, COL["bg"]], found[:, 2] if len(found) >= 8 else out[good, COL["bg"]])
            good = self._lit(frame, out[:, :2], good, starts, out, found[:, :2])
            found = np.vstack([found, out[good][:, cols]])
            rms = np.concatenate([rms, out[good, COL["rms"]]])
            if multi:
                frad, fsamp = np.concatenate([frad, crad[good]]), np.concatenate([fsamp, csamp[good]])
        if self.fast_rms_lim is None and len(cand) and self.learn and self._try_learned(frame, starts, out):
            # the table measured on this frame's balls describes them better: their fits again
            good = self._lit(frame, out[:, :2], self._good_fast(out))  # (out refitted in place)
            found = out[good][:, cols]
            rms = out[good, COL["rms"]]
        if self.fast_rms_lim is None and len(rms):
            # the typical residual of the first frame's balls is the noise (the model fits);
            # with it known, the robust weights of the first frame are set again
            self.noise = float(np.median(rms))
            self.fast_rms_lim = 3.0 * self.noise
            out = self._fit_fast(frame, starts)
            good = self._lit(frame, out[:, :2], self._good_fast(out))
            found = out[good][:, cols]
            rms = out[good, COL["rms"]]
            if self._start_radii():
                # balls of different radii: each candidate fitted with the table of its own
                multi = True
                out, crad, csamp = self._new_radii(frame, starts, np.zeros((0, 2)), np.zeros(0))
                good = self._lit(frame, out[:, :2], self._good_fast(out, crad))
                found = out[good][:, cols]
                rms = out[good, COL["rms"]]
                frad, fsamp = crad[good], csamp[good]
            self._search_ref = (frame8.copy(), found[:, :2].copy())  # (the frame may be the reader's buffer)
            if self._hl_min is not None and self._hl_off is None and not multi:
                # (balls of different radii: their highlights lie at offsets of different sizes)
                self._model_highlight(frame, found[:, :2])
        if self._hl_off is not None and self.fast_rms_lim is not None:
            found, rms = self._front_balls(frame, frame8, found, rms)
            if len(unlit) and self._front:
                found, rms = self._unlit_balls(frame, found, rms, unlit)
        # two fits that ended on one ball: the better one keeps it
        keep = _merge_duplicates_idx(np.column_stack([found[:, :2], np.zeros((len(found), 4)), rms]), 0.5 * r)
        found = found[keep]
        if multi:
            frad, fsamp = frad[keep], fsamp[keep]
        if self._pairs is None:
            from .chamber_silhouette import silhouette_look

            self._pairs = bool(self.pairs) and silhouette_look(self.template, self.r)
            # silhouettes: a track seen once in a heap of overlapping balls, not found again
            # for two frames, would next take a neighbour's detection (its gate has no speed)
            lk.young_max_gap = _YOUNG_GAP_SILHOUETTE if self._pairs else None
            # silhouettes: a detection of two overlapping balls lies between them; the velocity
            # from a line through the last few detections is pulled less than from the last two
            lk.fit_points = _FIT_POINTS_SILHOUETTE if self._pairs else 2
            tab, half, step = self.template
            self._centre_level = float(tab[int(round(half / step)), int(round(half / step)), 0])
        if self._pairs:
            # silhouettes: overlapping pairs fitted as the union of two discs
            from .chamber_silhouette import reduce_frame, split_pairs

            # one reduced copy of the frame for the patch searches of the pairs and the clusters
            small = reduce_frame(frame)
            pre_xy = found[:, :2].copy()  # (balls of different radii: each row's radius follows its ball)
            found, rms_p = split_pairs(frame, found, rms[keep], motion[0] if act else np.zeros((0, 2)),
                                       self.template, r_px=self.r, scale=self.scale, mask=self.mask,
                                       rms_lim=self.fast_rms_lim, gain_range=_GAIN_RANGE, noise=self.noise,
                                       inner_frac=self.inner_frac, outer_px=self._outer, log=self.pair_log,
                                       reduced=small)
            if self.clusters:
                # clusters of three or more overlapping silhouettes: the balls the pairs leave out
                from .chamber_cluster import add_cluster_balls

                found, _ = add_cluster_balls(frame, found, rms_p, self.template, r_px=self.r, scale=self.scale,
                                             mask=self.mask, rms_lim=self.fast_rms_lim, gain_range=_GAIN_RANGE,
                                             noise=self.noise, inner_frac=self.inner_frac, outer_px=self._outer,
                                             log=self.cluster_log, reduced=small)
            if multi:
                frad, fsamp = _radii_after(found[:, :2], pre_xy, frad, fsamp, self.r, 0.5 * r)
        det = np.column_stack([found[:, :2], frad if multi else np.full(len(found), r)]) if len(found) \
            else np.zeros((0, 3))
        levels = found[:, 2:].copy()  # rows of a new array: each track's own, no copy per track
        for t, j in lk.step(i, det, motion=motion):
            t.params = levels[j]
            if multi and np.isfinite(fsamp[j]):
                self._r_samples.setdefault(t.pid, []).append(float(fsamp[j]))
                self._r_median.pop(t.pid, None)

    def _front_balls(self, frame, frame8, found, rms):
        """``found`` and ``rms`` with the balls whose highlight alone shows them (:mod:`tracking.chamber_front`).

        Each one's centre is its band fit's where that passes and agrees with
        the highlight, else the highlight's; ``rms`` of the latter is the
        largest a fit may have (a merged duplicate keeps the fit).
        """
        from .chamber_front import (combine_centres, empty_samples, front_centres, learn_levels, offsets_from,
                                    outline_samples)

        if self._front is None:
            self._front = learn_levels(frame, frame8, found[:, :2], self.r, self._hl_off, scale=self.scale,
                                       wall=float(self._cold[0])) or False
            if self._front:
                self._front["hl_reach"] = self._hl_reach  # the highlights' centroids (highlight_balls)
            self._front_pool = empty_samples()
            self._front_calls = 0
            self._dim_pool = (np.zeros((0, 2)), np.zeros((0, 2)))
            self._dim_fitted = 0  # the pool's size at the last fit of the dim offsets
        if not self._front:
            return found, rms
        self._front_calls += 1
        if len(self._front_pool[0]) < _FRONT_POOL and (self._front_calls - 1) % _FRONT_POOL_EVERY == 0:
            # the offsets from the outlines of the isolated balls, pooled over the first frames
            new = outline_samples(frame, found[:, :2], self.r, scale=self.scale, contrast=self._contrast,
                                  shadow_arc=self._arc, centroid=lambda c: self._centroids(frame, c))
            self._front_pool = tuple(np.vstack([a, b]) for a, b in zip(self._front_pool, new))
            self._front = offsets_from(self._front, *self._front_pool)
        xy, levels, fit_rms, dim = front_centres(frame, frame8, found[:, :2], self.r, self._hl_off, self._front,
                                            scale=self.scale, min_signature=self._hl_min, mask=self.mask,
                                            fit=lambda st, oth: self._fit_fast(frame, st, others=oth),
                                            good=self._good_fast, cold=self._cold, agree_px=_HL_TOL_PX,
                                            centroid=lambda c: self._centroids(frame, c), with_dim=True,
                                            dim_highlights=self.dim_highlights, contrast=self._contrast,
                                            shadow_arc=self._arc, **self._alone_tests())
        inside = self._inside_idx(xy, self.r)
        found = np.vstack([found, np.column_stack([xy, levels])[inside]])
        fitted = np.concatenate([np.ones(len(rms), bool), np.isfinite(fit_rms[inside])])
        rms = np.concatenate([rms, np.where(np.isfinite(fit_rms), fit_rms, self.fast_rms_lim)[inside]])
        final = np.concatenate([np.zeros(len(rms) - len(dim[inside]), bool), dim[inside]])
        found[:, :2] = combine_centres(frame, found[:, :2], fitted, self.r, self._front, scale=self.scale,
                                       centroid=lambda c: self._centroids(frame, c), final=final)
        return found, rms

    def _alone_tests(self):
        """The tests of a ball shown by its broad highlight alone (``front_centres`` keywords; none elsewhere).

        Where the highlight is broad (wider than the least centroid window), the
        highlight of a ball mostly hidden behind another sticks out beside the
        one in front, and one cut by a ball in front has its centroid pulled by
        pixels: such a ball is taken only with its spot whole (``_HL_WHOLE`` of
        the clip's) or, cut to at least ``_HL_CUT_MIN`` of it, with its centre where
        the whole spot's would be, and no ball found by its band fit within
        ``_HL_ALONE_R`` radii.
        """
        if self._hl_reach <= _HL_REACH_MIN or self._hl_area is None:
            return {}
        return {"alone_claim_frac": _HL_ALONE_R, "min_spot_px2": _HL_WHOLE * self._hl_area,
                "cut_spot": (self._hl_area, _HL_CUT_MIN)}

    def _unlit_balls(self, frame, found, rms, unlit):
        """``found`` and ``rms`` with the tracks' fits ``unlit`` (rows of ``fit_balls``) refused only for
        their highlight, where :func:`tracking.chamber_front.unlit_fits` takes them (balls in shadow).

        Their centres are the fits' less the clip's fit offset (their highlight is not used).
        """
        from .chamber_fit import COL
        from .chamber_front import unlit_fits

        hc = self._centroids(frame, unlit[:, :2])
        keep = unlit_fits(found[:, :2], unlit[:, :2], hc, self.r, self._hl_off)
        if self.dim_highlights and len(self._dim_pool[0]) < _DIM_POOL:
            # balls in shadow: where their dim highlight is from the outline's centre, pooled
            from .chamber_front import dim_offsets_from

            d = hc - (unlit[:, :2] - self._front["fit_off"])
            use = np.isfinite(d).all(axis=1) & (np.hypot(*d.T) <= _DIM_OFF_R * self.r)
            self._dim_pool = (np.vstack([self._dim_pool[0], d[use]]), np.vstack([self._dim_pool[1], hc[use]]))
            n = len(self._dim_pool[0])
            if n >= _DIM_REFIT * self._dim_fitted or n >= _DIM_POOL:
                # fitted again as the pool grows by half (a robust fit per frame costs 2 ms)
                self._front = dim_offsets_from(self._front, *self._dim_pool)
                if self._front.get("dim_grad") is not None:
                    self._dim_fitted = n
        if not keep.any():
            return found, rms
        add = unlit[keep][:, [COL["x_px"], COL["y_px"], COL["bg"], COL["gain"], COL["bx"], COL["by"]]]
        add[:, :2] -= self._front["fit_off"]
        return np.vstack([found, add]), np.concatenate([rms, unlit[keep, COL["rms"]]])

    def _try_learned(self, frame, starts, out):
        """First frame: switch to the table learned from the balls found (:mod:`tracking.chamber_learn`)?

        The balls the model's table fits with a plausible gain and enough pixels
        (and the highlight, where the balls have one), whatever their residual,
        give the polar profile; its table (and the side where shadows fall, left
        out of every fit) replaces the model's if it lets at least
        ``_LEARN_GAIN`` times as many of this frame's candidates pass.  Then
        ``out`` holds the candidates' fits with it (in place) and True is returned.
        """
        from .chamber_fit import COL, OK as FAST_OK
        from .chamber_learn import learn_profile, table_from_profile

        ok = (out[:, COL["status"]] == FAST_OK) & (out[:, COL["gain"]] > _GAIN_RANGE[0]) \
            & (out[:, COL["gain"]] < _GAIN_RANGE[1]) & (out[:, COL["n_pix"]] > _MIN_PIX_FRAC * self._band_pix)
        ok = self._lit(frame, out[:, :2], ok)
        if ok.sum() < _LEARN_MIN:
            return False
        n_model = int(self._lit(frame, out[:, :2], self._good_fast(out)).sum())
        if n_model >= _LEARN_SKIP * ok.sum():
            return False  # the model's table already fits most balls that look like one
        others = np.where((out[:, COL["status"]] == FAST_OK)[:, None], out[:, :2], starts[:, :2])[~ok]
        saved = (self.template, self.r, self._arc, self._cold, self._band_pix, self._contrast, self._timg)
        xy = out[ok, :2]
        contrast = self._contrast
        rounds = _LEARN_ROUNDS
        if self._hl_min is not None:
            # the highlight sits at one offset from every ball's centre: consistent centres
            # whatever the fits were drawn to (a shadow beside the ball), learned once
            from .chamber_highlight import highlight_centroid

            hc = highlight_centroid(frame, xy, self.r, scale=self.scale, reach_px=self._hl_reach)
            fine = np.isfinite(hc).all(axis=1)
            if fine.sum() >= _LEARN_MIN:
                off = np.median(hc[fine] - xy[fine], axis=0)
                xy = hc[fine] - off
                rounds = 1
        for _ in range(rounds):
            # learn, fit the learning balls with what was learned, learn again from those centres
            learned = learn_profile(frame, xy, self.r, scale=self.scale, others=others)
            if learned is None:
                (self.template, self.r, self._arc, self._cold, self._band_pix, self._contrast, self._timg) = saved
                return False
            self.template = table_from_profile(learned)
            self.r = learned["r_px"]
            self._arc = learned["shadow_arc"]
            self._cold = np.array([learned["background"], 1.0, 0.0, 0.0])
            share = 1.0 if self._arc is None else 1.0 - self._arc[2] / math.pi
            self._band_pix = share * math.pi * ((self.r + self._outer) ** 2 - (self.inner_frac * self.r) ** 2)
            if rounds > 1:
                st = np.column_stack([xy, np.repeat(self._cold[None, :], len(xy), axis=0)])
                fit = self._fit_fast(frame, st)
                moved = fit[:, COL["status"]] == FAST_OK
                xy = np.where(moved[:, None], fit[:, :2], xy)
        # the ball's contrast in the band (the measured table also has the highlight in the middle)
        tab, half, step = self.template
        g = -half + step * np.arange(tab.shape[0])
        dist = np.hypot(g[None, :], g[:, None])
        self._contrast = float(np.abs(tab[..., 0][(dist >= self.inner_frac * self.r) & (dist <= self.r)]).max()) \
            or contrast
        if self.snap:
            from .chamber_snap import template_image

            self._timg = template_image(self.template, self.r, self._outer)
        st = starts.copy()
        st[:, 2:] = self._cold
        # the measured table describes the balls as well as it does the clip's typical one, which
        # may be less well than the model does its own balls: the residual allowed follows the
        # learning balls' (how much of the pixels' spread they leave, median)
        fit = self._fit_fast(frame, np.column_stack([xy, np.repeat(self._cold[None, :], len(xy), axis=0)]))
        conv = fit[:, COL["status"]] == FAST_OK
        if conv.sum() >= _LEARN_MIN:
            ratio = float(np.median(fit[conv, COL["rms"]] / np.maximum(fit[conv, COL["spread"]], 1e-12)))
            self._rms_spread = max(_MAX_RMS_SPREAD, _RMS_SPREAD_K * ratio)
        again = self._fit_fast(frame, st)
        n_learned = int(self._lit(frame, again[:, :2], self._good_fast(again)).sum())
        if n_learned < _LEARN_GAIN * max(n_model, 1):
            (self.template, self.r, self._arc, self._cold, self._band_pix, self._contrast, self._timg) = saved
            self._rms_spread = _MAX_RMS_SPREAD
            return False
        out[:] = again
        starts[:] = st
        self.learned = learned
        if rounds == 1:
            # where the highlight is from the learned centre (the edge circle's)
            self._hl_off = off - learned["offset_px"]
        return True

    def _model_highlight(self, frame, xy):
        """First frame, the model's table kept, the balls with a highlight: where it is from their centres.

        The front-lit balls' highlight path (fits refused where their highlight is
        not at its place, :meth:`_highlight_agrees`; new balls found by their
        highlights, :meth:`_front_balls`) runs with the learned table; the model's
        table needs the highlight's offset from its fits' centres, their median
        (from ``_LEARN_MIN`` balls on: else the path stays off).
        """
        hc = self._centroids(frame, xy)
        fine = np.isfinite(hc).all(axis=1)
        if fine.sum() >= _LEARN_MIN:
            self._hl_off = np.median(hc[fine] - xy[fine], axis=0)

    # -- balls of different radii (perspective) ---------------------------------
    def _start_radii(self):
        """First frame: do the balls differ in radius (:data:`_MULTI_R_MAD`)?  Then set up their tables.

        Only with the model's table (not a learned one) and the fast path; returns whether
        :attr:`radius_tables` is set.
        """
        rr = self._setup_radii
        if self.learned is not None or self.typical is None or len(rr) < 5:
            return False
        med = float(np.median(rr))
        if not 1.4826 * float(np.median(np.abs(rr - med))) > _MULTI_R_MAD * med:
            return False
        from .chamber_radii import RadiusTables

        hi = float(rr.max())
        self._rms_spread = max(self._rms_spread, _MULTI_RMS_SPREAD)
        self.radius_tables = RadiusTables(self.typical, _MULTI_R_RANGE[0] * hi, _MULTI_R_RANGE[1] * hi, self.r,
                                          shaded=self.model == "shaded")
        return True

    def _free_radii(self, frame, xy, r0, r_range):
        """Radii and centres of the balls at ``xy`` (n, 2) [px] from the full disk model's fit with
        the radius free (:func:`tracking.refine.fit_disks`, from the typical ball and radii ``r0``
        (n,), within ``r_range`` of them); NaN where it fails; and whether each fit is clean (its
        residual below :data:`_MULTI_CLEAN` times that of the first frame's clearest balls).

        The table's residual hardly changes with the radius (the centre, the gain and the
        background gradient make up for a table a pixel too large or too small), the full model's
        shading terms do not.  Started within a few per cent of the radius, its radius is
        0.00-0.16 px above the truth on the isolated balls of the perspective render's first frame
        at 0.6 m (median 0.07; the typical ball's, whose table the clip's radius goes with, is
        0.06 px above it in the orthographic render); from 15 % off, up to 0.5 px.
        """
        from .refine import OK as FULL_OK, fit_disks

        r0 = np.broadcast_to(np.asarray(r0, np.float64), (len(xy),))
        cand = np.column_stack([xy, r0, np.full(len(xy), 0.7)])
        out = fit_disks(frame, cand, scale=self.scale, mask=self.mask, exclude_neighbours=True,
                        inner_frac=self.inner_frac, max_shift_px=0.3 * float(np.max(r0, initial=self.r)),
                        model=self.model, r_range=r_range, init=np.repeat(self.typical[None, :], len(xy), axis=0),
                        s_max_px=1.2, sweeps=1)
        ok = out[:, 9] == FULL_OK
        clean = ok & (out[:, 6] < _MULTI_CLEAN * self._setup_rms)
        return np.where(ok, out[:, 2], np.nan), np.where(ok[:, None], out[:, :2], xy), clean

    def _new_radii(self, frame, starts, others, others_r):
        """New balls' fits ``(n, 12)``, radii ``(n,)`` [px] and radius samples ``(n,)`` (NaN: none).

        Each ball's radius is that of the full model's fit with the radius free
        (:meth:`_free_radii`), whose centre also starts the table's fit with the grid radius
        nearest it (``starts`` moved there in place); where that fails, the clip's radius.
        """
        samp, xy, _ = self._free_radii(frame, starts[:, :2], np.full(len(starts), self.r), _MULTI_R_NEW)
        # the fit from the clip's radius ends up to 0.5 px off a ball 15 % smaller (its edge width
        # and shading trade against the radius): again from where it ended
        again = np.nonzero(np.isfinite(samp))[0]
        rad = np.where(np.isfinite(samp), samp, self.r)
        samp2, xy2, clean2 = self._free_radii(frame, xy[again], rad[again], _MULTI_R_TRACK)
        fine = np.isfinite(samp2)
        samp[again[fine]], xy[again[fine]] = samp2[fine], xy2[fine]
        rad = np.where(np.isfinite(samp), samp, self.r)
        clean = np.zeros(len(starts), bool)
        clean[again] = clean2
        samp = np.where(clean, samp, np.nan)  # (a fit that is not clean gives the radius, no sample)
        starts[:, :2] = xy
        out = self._fit_fast(frame, starts, others=others, radii=rad, others_r=others_r)
        return out, rad, samp

    def _track_radius(self, t):
        """A track's radius [px]: the median of its free-radius samples (else its last detection's)."""
        smp = self._r_samples.get(t.pid)
        if not smp:
            return float(t.r[-1])
        med = self._r_median.get(t.pid)
        if med is None:
            # (every frame asks for every track's: most have not changed since)
            med = self._r_median[t.pid] = float(np.median(smp))
        return med

    def _update_radii(self, frame, i, out, good, trad, pids):
        """Tracks whose fits ``out`` passed (``good``; radii ``trad``, ids ``pids``): a new
        free-radius sample (:meth:`_free_radii`) for those with fewer than :data:`_MULTI_R_FEW`
        and every :data:`_MULTI_R_EVERY`-th frame of the others.

        Returns the radii (n,) with the new samples in their medians and the samples (n,)
        (NaN where none).
        """
        samp = np.full(len(trad), np.nan)
        # a track with few samples takes one every frame (a first one may be off)
        few = np.array([len(self._r_samples.get(int(q), ())) < _MULTI_R_FEW for q in pids], bool)
        sel = good & (few | ((pids + i) % _MULTI_R_EVERY == 0))
        if not sel.any():
            return trad, samp
        rs, _, clean = self._free_radii(frame, out[sel, :2], trad[sel], _MULTI_R_TRACK)
        samp[sel] = np.where(clean, rs, np.nan)
        trad = trad.copy()
        for j in np.nonzero(sel & np.isfinite(samp))[0]:
            trad[j] = float(np.median(self._r_samples.get(int(pids[j]), []) + [samp[j]]))
        # a track without a clean sample yet (a ball in front of one hidden behind it, whose
        # crescent makes the fit larger) takes the smallest of its fits' radii
        rough = np.zeros(len(trad), bool)
        rough[sel] = ~clean & np.isfinite(rs)
        for j in np.nonzero(rough)[0]:
            if not self._r_samples.get(int(pids[j])):
                trad[j] = min(trad[j], float(rs[np.searchsorted(np.nonzero(sel)[0], j)]))
        return trad, samp

    def _search_radii(self, frame8, claims, claims_r):
        """:func:`tracking.chamber_search.search_unclaimed` at radii :data:`_MULTI_VOTE_RATIO` apart
        over the claimed balls' range, each ball claiming the disc of its own radius ``claims_r``;
        the peaks of all, a peak within half a radius of a stronger one (votes in shares of a
        full rim) left out."""
        from .chamber_search import search_unclaimed

        lo, hi = float(claims_r.min()) / 1.05, float(claims_r.max()) * 1.05
        n = max(1, int(math.ceil(math.log(hi / lo) / math.log(_MULTI_VOTE_RATIO))))
        found = []
        for rv in lo * (hi / lo) ** ((np.arange(n) + 0.5) / n):
            c = search_unclaimed(frame8, float(rv), claims, mask=self.mask, claims_r=claims_r)
            c[:, 2] /= 2.0 * math.pi * rv
            found.append(c)
        cand = np.vstack(found)
        keep = _merge_duplicates_idx(np.column_stack([cand[:, :2], np.zeros((len(cand), 4)), -cand[:, 2]]),
                                     0.5 * lo)
        cand = cand[keep]
        return cand[np.argsort(-cand[:, 2], kind="stable")][:64]

    def _usual_background(self, bg, ref):
        """New balls whose fitted background is like that of the balls found (the drum's far wall).

        A fit on the edge of something large and dark (the hub) can explain
        the edge as a ball's limb on a dark background; a ball's background is
        the drum's wall like every other ball's.
        """
        if len(ref) < 8:
            return np.ones(len(bg), bool)
        med = float(np.median(ref))
        tol = max(_BG_MADS * 1.4826 * float(np.median(np.abs(ref - med))), _BG_TOL_FRAC * self._contrast)
        return np.abs(bg - med) <= tol

    def _retry(self, frame, starts, out, good, which, reach, others, radii=None, others_r=None):
        """Fits of ``which`` that failed, again from a start moved onto the ball by correlation.

        Only starts whose correlation peak shows a clear ball are tried; a retry
        that succeeds replaces its row of ``out`` and its start in ``starts``
        (both in place).  Returns the new ``good``.  ``radii`` and ``others_r``:
        the balls' and the others' radii where they differ (:meth:`_fit_fast`).
        """
        from .chamber_snap import snap_starts

        idx = np.nonzero(which & ~good)[0]
        if len(idx) == 0:
            return good
        xy, score = snap_starts(frame, starts[idx, :2], self._timg, reach, mask=self.mask,
                                min_score=_SNAP_MIN_SCORE)
        sel = score >= _SNAP_MIN_SCORE
        idx, xy = idx[sel], xy[sel]
        if len(idx) == 0:
            return good
        st = starts[idx].copy()
        st[:, :2] = xy
        st[:, 2:] = self._cold
        rad = None if radii is None else radii[idx]
        again = self._fit_fast(frame, st, others=others, radii=rad, others_r=others_r)
        ok = self._good_fast(again, rad)
        out[idx[ok]] = again[ok]
        starts[idx[ok]] = st[ok]
        good = good.copy()
        good[idx[ok]] = True
        return good

    def _calibrate_search(self, frame8, centres):
        """Median offset [px] from the vote peaks to the fitted centres of the same balls.

        Shading inside a ball (a lit half, a highlight) also votes, which
        shifts the peaks of one look by about the same vector for every ball.
        """
        from .chamber_search import search_unclaimed

        peaks = search_unclaimed(frame8, self.r, np.zeros((0, 2)), mask=self.mask, max_found=4 * len(centres) + 16)
        if len(peaks) == 0 or len(centres) == 0:
            return np.zeros(2)
        d = np.hypot(peaks[:, None, 0] - centres[None, :, 0], peaks[:, None, 1] - centres[None, :, 1])
        j = np.argmin(d, axis=1)
        near = d[np.arange(len(peaks)), j] < 0.8 * self.r
        if near.sum() < 3:
            return np.zeros(2)
        return np.median(centres[j[near]] - peaks[near, :2], axis=0)

    def _inside_idx(self, c, r):
        if self.drum is None or len(c) == 0:
            return np.arange(len(c))
        return np.nonzero(np.hypot(c[:, 0] - self.drum[0], c[:, 1] - self.drum[1]) < self.drum[2] - 0.5 * r)[0]

    def tracks(self, min_length: int = 5):
        """Linked tracks with at least ``min_length`` detections (or cut short by the clip's end).

        With ``fill_gaps`` (default), the frames of a gap the linker bridged are
        filled where the motion on both sides agrees (:mod:`tracking.chamber_gaps`).
        """
        if self.linker is None:
            return []
        # a track the clip's end cut short (begun fewer than min_length frames before it, found in
        # every frame since) is kept from two detections on: it had no frames left to reach the length
        end = self._last_frame
        kept = [t for t in self.linker.tracks() if len(t.frames) >= min_length
                or (len(t.frames) >= _TAIL_MIN and t.frames[-1] == end and end - t.frames[0] + 1 == len(t.frames))]
        # a ball found again under a new track, after its track turned away with another ball or
        # it bounced out of sight (within the longest gap the linker bridges), and two tracks that
        # went on each with the other ball after their images met
        from .chamber_rejoin import join_bounces, rejoin_tracks, swap_crossings

        lk = self.linker
        gap = lk.max_gap_long if lk.pass_px is not None else lk.max_gap
        kept = join_bounces(swap_crossings(rejoin_tracks(kept, self.r), self.r), self.r, max_gap=gap)
        if not self.fill_gaps:
            return kept
        from .chamber_gaps import fill_gaps

        return fill_gaps(kept, gap)


def _merge_duplicates_idx(out: np.ndarray, tol: float) -> np.ndarray:
    """Indices keeping one fit per ball: of fits closer than ``tol`` the one with the lowest rms."""
    n = len(out)
    if n < 2:
        return np.arange(n)
    order = np.argsort(out[:, 6])
    dropped = _merge_pass(np.ascontiguousarray(out[:, 0], dtype=np.float64),
                          np.ascontiguousarray(out[:, 1], dtype=np.float64), order, float(tol) * float(tol))
    return np.nonzero(~dropped)[0]


@njit(cache=True)
def _merge_pass(x, y, order, tol2):
    """The fits dropped by :func:`_merge_duplicates_idx`'s greedy pass (best rms first, ``order``).

    Two fits are close where ``(x_j - x_k)^2 + (y_j - y_k)^2 < tol2`` (squared distances written
    out per axis, as the n x n grid of the plain pass has them); a fit not dropped by a better one
    drops every fit close to it.  A fit with no other near it neither drops one nor is dropped.
    """
    n = x.shape[0]
    dropped = np.zeros(n, np.bool_)
    for q in range(n):
        j = order[q]
        if dropped[j]:
            continue
        for k in range(n):
            if k != j and (x[j] - x[k]) ** 2 + (y[j] - y[k]) ** 2 < tol2:
                dropped[k] = True  # a better fit claims its ball; the others near it go
    return dropped


__all__ = ["ChamberTracker", "find_drum", "drum_mask", "hough_candidates"]
