"""Drop-test mode: one ball (or a few) bouncing on a plate, searched only near where it will be.

Per frame, each active track is predicted (free flight under the known
acceleration: the parabola through the current flight's last detections, so
that one fit's scatter does not carry into the next start; a prediction that
would go through the plate is reflected at it, as a bounce does, and the flight
starts anew after that frame) and the edge-blurred disk model is fitted starting at
the prediction, on the frame's pixels around it only.  If that fit fails or
lands too far from the prediction, the window around the prediction is
searched with the cheap detector and the nearest candidate is fitted.  The
whole frame is scanned only at the start, when no ball is being followed, and
every ``rescan_every`` frames (for balls entering the view).

A silhouette that moves more than a small fraction of its radius per frame
is smeared along its path by the exposure: it is fitted with the radius free
to grow (a disk of the known radius would settle at one end of the streak) and
reported with its known radius.  A new ball gets the shaded model when that
explains it clearly better than the flat one, or when the two disagree on the
disk (on a silhouette they coincide).  A shaded ball is fitted only on the
part of its rim that shows an edge against the background (:mod:`tracking.rim`):
a side turned away from the light whose limb is as dark as the wall (ray-traced
steel) would hold the disk inside the ball there and pull the centre towards
the light; if that partial fit fails, the whole rim is fitted.  A shaded ball's
first frames (until its radius is anchored) are fitted again, backwards, once
the track has settled, so that they are fitted as every later frame is: with
the known radius and the shading carried over from the neighbouring frame.
Holding that radius, taken from the first fits, leaves a shaded ball with a
dark side some hundredths of a pixel off in radius and in centre; once the
track is complete its bounces set both (:mod:`tracking.contact`: at the
impact the centre is one radius from the plate line).

The plate line is found in the first frame (:func:`tracking.detect.find_plate_line`);
pixels below it never enter a fit, so the ball's mirror image in a polished
plate neither pulls the fit nor starts a track.  Without a visible plate line,
mirror tracks are recognised afterwards: a track that stays below another,
at the same x, moving the opposite way vertically.  A shiny front-lit ball in
turn mirrors the plate in its lower half, brighter than the shading model
describes: such a ball (:mod:`tracking.mirror` judges its first fits) is fitted
there on its rim only.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np

from .detect import find_candidates, find_plate_line
from .contact import contact_heights, radius_correction
from .fit_compare import common_rms
from .link import Track, estimate_accel
from .mirror import plate_side_residual
from .refine import N_FIT, OK, fit_disks
from .rim import edge_sectors, rim_contrast


#: Starting radii (factors of the detector's) tried for a new ball.
_START_R_FACTORS = (0.85, 1.0, 1.15, 1.3)
#: A followed ball keeps its size: fits may move the radius by this factor only.
_TRACKED_R_RANGE = (0.85, 1.15)
#: "auto" takes the shaded model when its rms is below this fraction of the flat
#: model's. Four more parameters on pure noise lower the rms by well under 1 %;
#: a front-lit ball in strong sensor noise (sigma 5 % of full scale) shows
#: 0.82, and a flat fit there settles on the lit part of the ball.
_SHADED_GAIN = 0.9
#: A new track needs a fit whose rms is below this fraction of the spread of its
#: pixels (the rms a fit with no ball would leave): a patch of noise on the
#: plate fits a small disk with an rms of 0.95-0.97 of its spread, a ball 0.5 or less.
_MIN_STRUCTURE = 0.8
#: A new track's rim must show an edge: the upper quartile, over the rim's sectors in
#: the frame, of the jump between the rings just inside and just outside the fitted rim
#: (:func:`tracking.rim.rim_contrast`) in units of its standard error. Light falling off
#: into a frame corner (vignetting) that a shaded disk fits shows 0.7-2.0 (rendered drop
#: clips, 26 such fits), balls 3.7 (sensor noise 5 % of full scale) to 160.
_MIN_RIM_Z = 2.7
#: In a new track's first frames the window search's fit replaces the predicted
#: one only if its rms is lower by this factor: the two fit different pixel sets
#: with different robust weights, and in strong noise an rms 1 % lower can
#: belong to a disk 4 px off on a shaded ball.
_ALT_GAIN = 0.95
#: The band a fit takes reaches this far [px] (plus its edge width) outside the rim
#: (:func:`tracking.refine.fit_disks`'s ``outer_px``); two fits are compared on it.
_OUTER_PX = 3.0
#: Silhouettes (flat model) are fitted from a cold start every frame, not warm from the previous
#: frame's levels and edge width: a warm fit takes its robust weights at its start, so pixels a
#: moving ball's leading edge put off the start's model are weighted out and the fit stays
#: behind, and the next prediction (from those detections) carries the lag on.  With an exposure
#: of a whole frame (streaks of 3.5 px) the backlit default drop render was 0.66 px behind for
#: tens of frames (rms 0.196 px; cold 0.0053); the default 0.0076 -> 0.0040, the benchmark's TIFF
#: clip 0.0113 -> 0.0074, its mp4 0.0208 -> 0.0157; about 10 % more CPU a frame.  A shaded ball
#: keeps the warm start (its shading is not found again from a cold start in every frame).
_COLD_FLAT = True
#: A fit centred more than this fraction of its radius outside the frame is not reported: the
#: ball has left the view but for a sliver (less than about a fifth of its disk shows), whose
#: fit is off by up to 2 px (a ball launched sideways out of the frame).
_OFF_FRAME_FRAC = 0.5
#: A fit further than this fraction of the radius (plus 1 px) from the prediction
#: along the plate is another object: a bounce changes the motion normal to the
#: plate, and along it only by the friction impulse, a small part of a frame's path.
_ALONG_FRAC = 0.25


#: Rim directions measured for a shaded ball; a run of at least _SECTOR_RUN of them
#: (90 degrees) whose rim contrast is below _SECTOR_FRAC of the strongest is a side
#: without an edge and stays out of the fit (:mod:`tracking.rim`).  Tried on
#: ray-traced front-lit footage: 0.35 of the strongest (or runs of 3) also cuts
#: the sectors where the rim turns from bright to dark on the project's own
#: renders, and the fit there gets lopsided; 0.45 leaves a half-lit sector in
#: that pulls the centre 0.05 px.
_N_SECTORS = 16
_SECTOR_FRAC = 0.5
_SECTOR_RUN = 4
#: ... and only while the ball's rim is this far clear of the plate line [px].
_SECTOR_PLATE_PX = 3.0
#: A track whose whole rim showed an edge in this many frames in a row is measured
#: again only every _SECTOR_EVERY frames (about 0.05 ms a frame on a 12.5 px ball).
_SECTOR_QUIET = 10
_SECTOR_EVERY = 8

#: A ball moving faster than this fraction of its radius per frame is smeared
#: along its path (motion blur over the exposure): a disk of the known radius
#: fitted to the streak settles at one end of it, up to ~1.5 px off at 250 fps,
#: while a disk free to grow stays on the streak's centre by symmetry.
_BLUR_SPEED_FRAC = 0.08
#: ... and the fitted radius may then grow by this fraction of the path per frame.
_BLUR_R_GROWTH = 0.6
#: ... but not shrink below this fraction of the known radius.
_BLUR_R_MIN = 0.95
#: ... and its fit starts with an edge width of this fraction of the path per frame.
_BLUR_S_FRAC = 0.15

#: A shaded ball's first frames are fitted again once the track has this many: the
#: radius is then anchored (:attr:`tracking.link.Track.radius`, 15 detections) and
#: the shading known from a warm-started run.  Until then each frame's fit starts
#: cold, learns the shading from that frame alone with the radius still free, and
#: can settle in another minimum: on ray-traced front-lit footage 0.2-0.4 px off
#: towards the light in the first 5-10 frames while the rest of the track is
#: within 0.05-0.1 px.  The refit runs backwards from the 15th frame, each fit
#: warm-started from the one after it, as every later frame is.
#:
#: The radius a shaded ball is held to is the median of its first 5 (cold, radius
#: free) fits, and with the dark side's sectors left out the centre moves by about
#: the radius error towards the lit arc: on the POV-Ray clips with the key light at
#: 20 / 80 degrees the radius comes out 10.061 / 9.931 px (truth 10) and the centre
#: 0.059 px off in x / 0.063 px in y, nearly all of their 0.067 / 0.069 px rms (held
#: to the true radius: 0.027 px at 20 degrees).  Free-radius shaded fits are biased
#: by -0.03 to +0.12 px depending on the light (cold starts at the truth: level -0.03,
#: 20 degrees +0.10; warm-started: +0.003 / +0.12), as the radius trades with the
#: shading and with the fading rim where the lit side turns dark, so neither more of
#: them nor warm-started ones give a better anchor (tracked with the radius free all
#: along: 20 / 80 degrees 10.13 / 10.08 px; band from 0.75 or 0.85 r, or sectors cut at
#: 0.7 of the strongest rim: 10.07-10.36 px); a per-direction edge fit (logistic
#: with a linear ramp inside) finds the lit rim 0.07 px inside on all POV-Ray lights but
#: 0.3 px on the own renders' bright side (0.0 on their dark rim), so it cannot set it either.
#: The bounces do (``_SENS_FRAMES``, :mod:`tracking.contact`): 20 / 80 degrees 9.977 /
#: 10.003 px, centres 0.035 / 0.035 px rms.
_REFIT_EARLY = 15

#: A young shaded track keeps of each of its frames (for that refit) only the pixels within this
#: many of its radii (+ _EARLY_REACH_PX) of its detection, in a frame-sized array of zeros: the
#: refit and the radius check read at most ~2 r + 8 px from it (a start within 0.25 r of the
#: detection, a centre free to move 0.5 r + 1 px, the band reaching r + 3 px + the edge width,
#: the rim contrast r + 2.2 px).  A whole 640x800 frame copied is 0.1-0.25 ms, 15 times a track.
_EARLY_REACH_R = 2.5
_EARLY_REACH_PX = 20.0

#: A shaded ball's held radius is checked against its bounces (:mod:`tracking.contact`): the
#: centres' shift per pixel of held radius is measured on up to this many of its first
#: frames fitted with rim sectors (and at least _SENS_MIN of them), each fitted with the
#: radius held this far [px] either side of the anchor.
_SENS_FRAMES = 6
_SENS_MIN = 3
_SENS_DR = 0.1

#: A tracked ball's (warm-started) fit takes the pixels further than this [px] from
#: its rim on a checkerboard only (:func:`tracking.refine.fit_disks`, ``thin_px``):
#: 25 % fewer pixels per pass (661 -> 498 on a 12.5 px ball).  The rim, which sets
#: the centre, keeps all its pixels and so weighs more against the shading and the
#: background.  Tried on the project's own renders and the POV-Ray level, level
#: mp4, tilted and backlit clips (not the 20 / 80 degree ones): 1.5, 2 and 3 px give
#: own front-lit mp4 0.096 / 0.096 / 0.094 px (0.091 without), front-lit png 0.033 /
#: 0.034 / 0.036 (0.038), backlit png 0.0055 / 0.0056 / 0.0071 (0.0088), POV-Ray
#: level mp4 0.099 / 0.097 / 0.098 (0.097), backlit 0.029 / 0.039 / 0.047 (0.043);
#: with the two conditions below (2 px) backlit png 0.0071 and POV-Ray backlit 0.031.
_THIN_PX = 2.0
#: ... while the ball's last fit left an rms below this fraction of its pixels'
#: spread: in strong sensor noise (5 % of full scale: 0.42-0.49; the own renders and
#: the POV-Ray clips 0.03-0.14) every pixel counts, and thinned fits there stray
#: 1.6 px in a frame where whole ones stay within 1.05 px.
_THIN_MAX_RMS_FRAC = 0.25
#: ... and its first two steps are taken unchecked below this [px] (``fit_disks(take_px=...)``):
#: 4.0 -> 2.8 passes per fit on the own front-lit mp4 (0.01 px: 3.3, 0.02: 3.0), rms
#: 0.0959 -> 0.0956 px; own front-lit png, backlit mp4 and the POV-Ray clips within 0.0002 px.
#: Not in strong noise (no thinning there either): every step is checked.
_TAKE_PX = 0.03
#: ... once the ball's last fit took at most this many passes (it started at its minimum):
#: right after a bounce the carried shading is off and an unchecked step stops a fit that is
#: still sliding (POV-Ray 80 degree light, every thinned fit: 0.2 px off for six frames).
_TAKE_AFTER_PASSES = 4
#: ... and fails (then a cold start and the window search follow) when its centre moves
#: further than this fraction of the radius (+ 1 px) from the prediction, not 0.5: a thinned,
#: warm fit started on the far side of an unforeseen bounce can slide 5 px into a wrong
#: minimum and be kept (a ball before the plate's face, tests/test_track_unseen.py).
_STEADY_SHIFT_FRAC = 0.25

#: The prediction is the free-flight parabola (the known acceleration, position and
#: velocity fitted) through the last this many detections of the current flight:
#: extrapolated from the last two alone it carries their scatter sqrt(5) times,
#: and the robust weights taken at it hold the fit towards it.
_PRED_POINTS = 8
#: ... and a detection further than this [px] from the parabola of the ones before it
#: starts a new flight (centre scatter is 0.01-0.1 px; a bounce moves it pixels).
_FLIGHT_BREAK_PX = 0.5

#: A front-lit shaded ball held at its known radius is fitted, on the plate's side of the line
#: through its centre parallel to the plate, on its rim only: the pixels more than this [px]
#: inside the rim stay out (``fit_disks(lower_rim_px=...)``).  A polished plate is mirrored in
#: the ball's lower half, a band brighter than the shading model (a function of the light
#: direction alone) describes, whose reach in from the limb depends on the height above the
#: plate (just inside the lower limb the grazing reflections pass over the plate's far edge to
#: the wall when the ball is high); the fit tilted the shading to take it in and read the
#: centre high.  Fitted warm, frame after frame, with the radius held at the truth, on the
#: front-lit POV-Ray clips (data_samples.povray_drop): y bias without / with (1.5, 2 px)
#: level -0.030 / +0.021 / +0.016 px, tilted -0.029 / +0.021 / +0.014, key light 20 degrees
#: -0.011 / +0.025 / +0.018, 45: -0.025 / +0.021 / +0.013, 80: +0.016 / +0.020 / +0.020,
#: 135: -0.037 / +0.012 / +0.001, and 135 with the plate kept out of the ball's reflections
#: +0.008 / +0.019 / +0.015: with the band left out every clip shows about the plate-free
#: offset (the bounces' radius check takes that in), and the dependence on the height above
#: the plate falls from up to 0.05 px (level: +0.004 / -0.015 / -0.045 px for gaps of 0-40 /
#: 40-80 / > 80 px) to 0.01-0.03.  Tracked (all frames, centre rms): 1 / 1.5 / 2 / 2.5 / 3 px
#: give level 0.040 / 0.027 / 0.031 / 0.035 / 0.037 px (0.043 without), tilted 0.054 / 0.030
#: / 0.033 / 0.037 / 0.040 (0.048), key light 20 degrees 0.054 / 0.042 / 0.037 / 0.034 / 0.033
#: (0.035), 135 degrees 0.040 / 0.038 / 0.039 / 0.043 / 0.047 (0.053); 2 px is the one that
#: leaves no clip worse by more than 0.002 px.  Silhouettes (darker on average than the background,
#: :func:`_front_lit`) keep the whole band: they mirror nothing bright, and the fewer pixels only
#: add scatter (POV-Ray backlit 0.032 -> 0.037 px).
_LOWER_RIM_PX = 2.0
#: ... as long as the ball shows the plate there: its first this many fits with the band left out
#: are judged (:func:`tracking.mirror.plate_side_residual`), and a ball whose left-out band
#: differs from the model by less than _MIRROR_RATIO times the fit's rms (median over them)
#: is fitted on its whole band from then on (and its first frames refitted so, ``_REFIT_EARLY``).
#: Radius at the truth, band left out, every tenth frame: the front-lit POV-Ray clips 2.1 (key
#: light 20 degrees) to 3.5 (level), the 135 degree clip with the plate kept out of the ball's
#: reflections 0.8, the project's own front-lit renders (shading of the model's kind, no
#: reflection) 0.2-0.5: fitted on the whole band they are 0.033 / 0.095 px (png / mp4), with
#: it left out 0.045 / 0.103.
_MIRROR_FRAMES = 7
_MIRROR_RATIO = 1.5


def _fit_shape(t, model_fix_r, speed):
    """(fix_radius, r_range, blurred) for a fit of track ``t`` moving ``speed`` px/frame."""
    known = model_fix_r and len(t.r) >= 5  # a ball seen in 5 frames has a known radius
    r = t.radius
    # silhouettes only: a shaded ball's disk free to grow and move settles on
    # its lit part in strong noise, a worse error than the smear's
    if speed > _BLUR_SPEED_FRAC * r and getattr(t, "model", "flat") == "flat":
        # smear only ever makes the ball look larger; a lower bound below 1 lets a
        # shaded fit shrink onto the lit part of the ball
        return False, (_BLUR_R_MIN, _TRACKED_R_RANGE[1] + _BLUR_R_GROWTH * speed / r), True
    return known, _TRACKED_R_RANGE, False


def _window_copy(frame, x, y, r):
    """``frame``'s pixels within ``_EARLY_REACH_R * r + _EARLY_REACH_PX`` of ``(x, y)`` (a square),
    zeros elsewhere, in a frame-sized array (np.zeros: the pages left untouched cost nothing)."""
    half = _EARLY_REACH_R * r + _EARLY_REACH_PX
    h, w = frame.shape
    x0, x1 = max(0, int(math.floor(x - half))), min(w, int(math.ceil(x + half)) + 1)
    y0, y1 = max(0, int(math.floor(y - half))), min(h, int(math.ceil(y + half)) + 1)
    out = np.zeros(frame.shape, frame.dtype)
    out[y0:y1, x0:x1] = frame[y0:y1, x0:x1]
    return out


def _front_lit(frame, x, y, r, bg, scale):
    """Is the ball at ``(x, y, r)`` [px] brighter on average inside 0.8 r than its fitted background
    ``bg`` (scaled units): a front-lit ball that mirrors its surroundings, not a silhouette?"""
    h, w = frame.shape
    ri = 0.8 * r
    x0, x1 = max(0, int(math.ceil(x - ri))), min(w - 1, int(math.floor(x + ri)))
    y0, y1 = max(0, int(math.ceil(y - ri))), min(h - 1, int(math.floor(y + ri)))
    if x1 < x0 or y1 < y0:
        return False
    yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    inside = (xx - x) ** 2 + (yy - y) ** 2 <= ri * ri
    return bool(inside.any() and frame[y0:y1 + 1, x0:x1 + 1][inside].mean() * scale > bg)


@contextmanager
def _one_cv_thread():
    """OpenCV on one thread meanwhile: a full-frame scan (640x800 at half size) costs 1.5 ms of
    CPU on two threads and 1.1 ms on one (the same candidates); drop mode runs on one core."""
    import cv2

    n = cv2.getNumThreads()
    if n == 1:
        yield
        return
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(n)


def _off_frame(row, shape):
    """Is the fitted disk ``row`` (x, y, r first) centred more than ``_OFF_FRAME_FRAC`` of its radius
    outside the frame (about a fifth of it or less in view)?"""
    h, w = shape
    lim = _OFF_FRAME_FRAC * row[2]
    return row[0] < -lim or row[0] > w - 1 + lim or row[1] < -lim or row[1] > h - 1 + lim


def _plate_y(plate, x):
    return plate[0] + plate[1] * x


def _bounce(plate, x, y, r, restitution_guess=0.8):
    """Reflect a predicted centre that went through the plate back above it."""
    if plate is None:
        return y
    y_contact = _plate_y(plate, x) - r
    if y > y_contact:
        return y_contact - restitution_guess * (y - y_contact)
    return y


class DropTracker:
    """Follow a few balls through a drop-test video; see the module notes.

    Parameters
    ----------
    bit_depth : int
        Significant bits of the samples.
    accel : (ax, ay) or None
        Acceleration in the image [px/frame^2] (gravity); None: estimated.
    r_min_px, r_max_px : float
        Ball radii accepted by the detector [px].
    max_balls : int
        At most this many simultaneous tracks.
    rescan_every : int
        Full-frame scan period [frames] while balls are being followed.
    max_gap : int
        Frames a track may go undetected before it ends.
    downscale : int
        Reduction of the full-frame scans.
    refine : bool
        Fit the disk model (else the detector's centre is used: faster, coarse).
    window_scale : float
        Search window half-size in ball radii around the prediction, for the
        fallback search.
    plate_line : (y0_px, slope) or None or "auto"
        The plate's top edge; "auto" finds it in the first frame.
    inner_frac : float or None
        Inner edge of the fitted band (fraction of r), see :func:`fit_disks`;
        None: 0.5 for silhouettes, 0.6 for shaded balls.
    model : {"auto", "flat", "shaded"}
        Brightness model of the fit; "auto" picks per track, from its first
        detection, the shaded model when it explains the ball clearly better.
    rim_sectors : bool
        Fit a shaded ball only on the part of its rim that shows an edge
        against the background (:mod:`tracking.rim`): where the limb is as
        dark as the wall the fit would settle inside the ball.
    """

    def __init__(self, *, bit_depth=8, accel=None, r_min_px=3.0, r_max_px=80.0, max_balls=4,
                 rescan_every=50, max_gap=8, downscale=2, refine=True, window_scale=2.5,
                 plate_line="auto", inner_frac=None, model="auto", rim_sectors=True):
        self.bits = bit_depth
        self.scale = 1.0 / (2**bit_depth - 1)
        self._fixed_accel = accel
        self.accel = accel if accel is not None else (0.0, 0.0)
        #: the acceleration is known (given, or estimated from the tracks once)
        self._accel_known = accel is not None
        self.r_min = r_min_px
        self.r_max = r_max_px
        self.max_balls = max_balls
        self.rescan_every = rescan_every
        self.max_gap = max_gap
        self.downscale = downscale
        self.refine = refine
        self.window_scale = window_scale
        self.plate = plate_line
        self.inner_frac = inner_frac
        self.model = model
        self.rim_sectors = rim_sectors
        self.model_fix_r = True
        self.active: list[Track] = []
        self.finished: list[Track] = []
        self._next = 0
        self._last_scan = -10**9
        self.n_scans = 0
        self.n_fallbacks = 0
        self.n_refits = 0
        self.n_contact_fixes = 0
        #: index into each track's detections where its current flight starts
        self._flight: dict[int, int] = {}
        #: frames in a row in which each track's whole rim showed an edge (no sectors left out)
        self._sec_quiet: dict[int, int] = {}
        #: each track's last fit: passes over its pixels
        self._passes: dict[int, int] = {}
        #: each track's last fit: rms over the spread of its pixels
        self._rms_frac: dict[int, float] = {}
        #: the pixels around each young shaded track in its frames (_window_copy; a caller may reuse
        #: its buffer), by track id
        self._early: dict[int, dict[int, np.ndarray]] = {}
        #: per track, per detection: was the fit on part of the rim (sectors)?
        self._sec_used: dict[int, list] = {}
        #: per shaded track: shift of its centre per pixel of held radius (sx, sy), see _SENS_FRAMES
        self._r_sens: dict[int, tuple[float, float]] = {}
        #: tracks whose held radius was checked against their bounces already
        self._contact_done: set[int] = set()
        #: per shaded track: is it front-lit (:func:`_front_lit`, judged in its first frame)?
        self._lit: dict[int, bool] = {}
        #: per front-lit track: does it mirror the plate (``_MIRROR_FRAMES``), once judged ...
        self._mirror: dict[int, bool] = {}
        #: ... from these residual ratios of its first fits with the lower band left out
        self._mirror_seen: dict[int, list] = {}

    # -- helpers -------------------------------------------------------------
    def _edge_sectors(self, frame, x, y, r, model):
        """For a shaded ball: the rim sectors that show an edge (see :mod:`tracking.rim`), else None."""
        if model != "shaded" or not self.refine or not self.rim_sectors:
            return None
        if self.plate is not None and _plate_y(self.plate, x) - y < r + _SECTOR_PLATE_PX:
            return None  # the rim cut by the plate line: its lower sectors are no evidence
        c, se = rim_contrast(frame, x, y, r, n_sectors=_N_SECTORS, scale=self.scale, plate_line=self.plate)
        return edge_sectors(c, se, _SECTOR_FRAC, _SECTOR_RUN)

    def _rim_only_below(self, t):
        """Fit track ``t`` (held at its radius) on its plate side on the rim only
        (``_LOWER_RIM_PX``)?  A front-lit shaded ball, until its first fits show that it does not
        mirror the plate (``_MIRROR_FRAMES``)."""
        return (_LOWER_RIM_PX is not None and self.plate is not None and self._lit.get(t.pid, False)
                and self._mirror.get(t.pid, True))

    def _judge_mirror(self, frame, t, row, par, sec):
        """Add a fit that left track ``t``'s lower band out to the judgement whether it mirrors
        the plate (:mod:`tracking.mirror`, ``_MIRROR_FRAMES``)."""
        res = plate_side_residual(frame, par, scale=self.scale, plate_line=self.plate,
                                  inner_frac=self._inner_frac("shaded"),
                                  lower_rim_px=_LOWER_RIM_PX, sectors=sec)
        if not (math.isfinite(res) and row[6] > 0):
            return
        seen = self._mirror_seen.setdefault(t.pid, [])
        seen.append(abs(res) / row[6])
        if len(seen) >= _MIRROR_FRAMES:
            self._mirror[t.pid] = bool(np.median(seen) > _MIRROR_RATIO)

    def _track_sectors(self, frame, t, p, i):
        """:meth:`_edge_sectors` for track ``t`` at its prediction ``p`` in frame ``i``; a track whose
        whole rim has shown an edge in its last ``_SECTOR_QUIET`` frames is measured again only
        every ``_SECTOR_EVERY`` frames (its lighting does not change from frame to frame)."""
        quiet = self._sec_quiet.get(t.pid, 0)
        if quiet >= _SECTOR_QUIET and i % _SECTOR_EVERY:
            return None
        sec = self._edge_sectors(frame, p[0], p[1], p[2], t.model)
        self._sec_quiet[t.pid] = quiet + 1 if sec is None else 0
        return sec

    def _fit(self, frame, cands, max_shift, model="flat", r_range=(0.7, 1.4), fix_radius=False,
             init=None, with_params=False, sectors=None, thin=None, take=False, lower_rim=False):
        """One :func:`fit_disks` call with the tracker's settings; ``lower_rim``: a shaded ball held
        at its radius is fitted on its plate side on the rim only (``_LOWER_RIM_PX``)."""
        if not self.refine:
            out = np.zeros((len(cands), N_FIT))
            out[:, :3] = cands[:, :3]
            return (out, None) if with_params else out
        inner = self._inner_frac(model)
        out, par = fit_disks(frame, cands, scale=self.scale, plate_line=self.plate,
                             inner_frac=inner, max_shift_px=max_shift, model=model, r_range=r_range,
                             fix_radius=fix_radius, init=init, return_params=True, sectors=sectors,
                             settle=sectors is not None, thin_px=thin,
                             take_px=_TAKE_PX if take else None,
                             lower_rim_px=_LOWER_RIM_PX if lower_rim and model == "shaded" and fix_radius else None)
        return (out, par) if with_params else out

    def _best_of_starts(self, frame, cands, max_shift, model):
        """Fit from several starting radii and keep, per candidate, the fit with the lowest rms.

        The detector's radius can be well off for a shaded ball (a dark rim on a
        dark ground), and a shaded fit started too small can settle on a smaller
        disk inside the ball.
        """
        best = None
        for f in _START_R_FACTORS:
            c = cands.copy()
            c[:, 2] *= f
            out = self._fit(frame, c, max_shift, model)
            if best is None:
                best = out
                continue
            better = (out[:, 9] == OK) & ((best[:, 9] != OK) | (out[:, 6] < best[:, 6]))
            best[better] = out[better]
        return best

    def _fit_new(self, frame, cands, max_shift):
        """Fit new balls with both models (if "auto"); return rows and the model of each."""
        if self.model != "auto" or not self.refine:
            m = "flat" if self.model == "auto" else self.model
            return self._fit(frame, cands, max_shift, m), [m] * len(cands)
        flat = self._best_of_starts(frame, cands, max_shift, "flat")
        shaded = self._best_of_starts(frame, cands, max_shift, "shaded")
        rows, models = [], []
        for a, b in zip(flat, shaded):
            # on a silhouette the shaded model reduces to the flat one (same disk); where
            # the two disks disagree the flat one has settled on the lit part
            apart = a[9] == OK and (math.hypot(a[0] - b[0], a[1] - b[1]) > 0.2 * b[2]
                                    or abs(a[2] - b[2]) > 0.15 * b[2])
            use_b = b[9] == OK and (a[9] != OK or b[6] < _SHADED_GAIN * a[6] or (apart and b[6] < a[6]))
            rows.append(b if use_b else a)
            models.append("shaded" if use_b else "flat")
        return np.array(rows), models

    def _along_ok(self, row, pred):
        """Is a fit within reach of the prediction along the plate (``_ALONG_FRAC`` r + 1 px)?"""
        slope = self.plate[1] if self.plate is not None else 0.0
        n = math.hypot(1.0, slope)
        along = ((row[0] - pred[0]) + slope * (row[1] - pred[1])) / n
        return abs(along) <= _ALONG_FRAC * pred[2] + 1.0

    def _below_plate(self, x, y, r):
        return self.plate is not None and y > _plate_y(self.plate, x) - 0.5 * r

    def _scan(self, frame, i):
        self.n_scans += 1
        self._last_scan = i
        with _one_cv_thread():
            c = find_candidates(frame, bit_depth=self.bits, r_min_px=self.r_min, r_max_px=self.r_max,
                                downscale=self.downscale)
        if len(c) == 0:
            return
        keep = []
        for row in c:
            x, y, r = row[:3]
            if self._below_plate(x, y, r):
                continue  # mirror image in the plate
            near = any(math.hypot(x - t.x[-1], y - t.y[-1]) < 1.5 * (r + t.radius) for t in self.active)
            if not near:
                keep.append(row)
        if not keep:
            return
        keep = np.array(keep)[: max(0, self.max_balls - len(self.active))]
        if len(keep) == 0:
            return
        out, models = self._fit_new(frame, np.column_stack([keep[:, :3], np.full(len(keep), 0.7)]),
                                    max_shift=float(keep[:, 2].max()))
        for row, m in zip(out, models):
            if row[9] == OK and self.refine:
                # a second fit from the first one's result: the detector's start can be
                # a few pixels off, outside the first fit's reliable reach
                again = self._fit(frame, np.array([row[:4]]), max_shift=0.5 * row[2], model=m,
                                  sectors=self._edge_sectors(frame, row[0], row[1], row[2], m))[0]
                if again[9] == OK:
                    row = again
            if row[9] != OK or self._below_plate(row[0], row[1], row[2]):
                continue
            if self.refine and not row[6] < _MIN_STRUCTURE * row[10]:
                continue  # the fit explains no more than noise: nothing there
            if self.refine and not self._rim_is_edge(frame, row):
                continue  # a smooth dip in the light, no edge: nothing there
            t = Track(self._next)
            self._next += 1
            t.add(i, float(row[0]), float(row[1]), float(row[2]))
            self._sec_used[t.pid] = [False]  # this frame is fitted again (_refit_early) if shaded
            t.s = row[3] if self.refine else 0.7
            t.bg = float(row[4]) if self.refine else None
            t.model = m
            t.uncertain = 3  # no velocity yet: check the first frames with a window search
            self.active.append(t)
            if m == "shaded" and self.refine:
                self._early[t.pid] = {i: _window_copy(frame, row[0], row[1], row[2])}
                self._lit[t.pid] = _front_lit(frame, row[0], row[1], row[2], t.bg, self.scale)

    def _rim_is_edge(self, frame, row) -> bool:
        """Whether the fit ``row``'s rim shows an edge (see ``_MIN_RIM_Z``)."""
        c, se = rim_contrast(frame, row[0], row[1], row[2], n_sectors=_N_SECTORS, scale=self.scale,
                             plate_line=self.plate)
        ok = np.isfinite(c) & (se > 0)
        return bool(ok.sum() >= 4 and np.percentile(np.abs(c[ok]) / se[ok], 75) >= _MIN_RIM_Z)

    def _search_window(self, frame, t, px, py, i, sectors=None):
        """Fallback: cheap detection in a window around the prediction.

        Returns None, or the fit of the candidate nearest the prediction: its row
        (:data:`tracking.refine.FIT_COLUMNS`), full parameters (None without ``refine``) and start.
        """
        self.n_fallbacks += 1
        r = t.radius
        vx, vy = t.velocity(self.accel)
        half = self.window_scale * r + 2.0 * math.hypot(vx, vy) + 4.0
        h, w = frame.shape
        x0 = max(0, int(px - half))
        x1 = min(w, int(px + half) + 1)
        y0 = max(0, int(py - half))
        y1 = min(h, int(py + half) + 1)
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        crop = frame[y0:y1, x0:x1]
        mask = None
        if self.plate is not None:
            yy, xx = np.mgrid[y0:y1, x0:x1]
            mask = (yy <= _plate_y(self.plate, xx) - 0.5).astype(np.uint8)
        # the ball's own background level (from its last fit) is a better
        # background than a median over a window that may hold the plate edge
        bg = t.bg * 255.0 if t.bg is not None else None
        c = find_candidates(crop, bit_depth=self.bits, r_min_px=0.6 * r, r_max_px=1.6 * r, downscale=1,
                            mask=mask, bg=bg)
        if len(c) == 0 and bg is not None:
            # the ball moved in front of something brighter or darker than where its level
            # was learnt (a plate's top face seen from a camera looking down, a shadow):
            # judge it against the window's own background instead
            c = find_candidates(crop, bit_depth=self.bits, r_min_px=0.6 * r, r_max_px=1.6 * r,
                                downscale=1, mask=mask)
        if len(c) == 0:
            return None
        c[:, 0] += x0
        c[:, 1] += y0
        c = np.array([row for row in c if not self._below_plate(row[0], row[1], row[2])])
        if len(c) == 0:
            return None
        j = int(np.argmin(np.hypot(c[:, 0] - px, c[:, 1] - py)))
        fixed, r_range, _ = _fit_shape(t, True, math.hypot(vx, vy))
        out, par = self._fit(frame, np.array([[c[j, 0], c[j, 1], r, t.s]]), max_shift=r, model=t.model,
                             r_range=r_range, fix_radius=fixed, with_params=True, sectors=sectors,
                             lower_rim=self._rim_only_below(t))
        if out[0, 9] != OK:
            return None
        return out[0], None if par is None else par[0], (float(c[j, 0]), float(c[j, 1]))

    def _predict(self, t, i):
        """Centre expected in frame ``i``: see ``_PRED_POINTS``; from the last two detections while
        the flight has fewer than three."""
        a0 = self._flight.get(t.pid, 0)
        m = min(len(t.frames) - a0, _PRED_POINTS)
        if m >= 4:
            # a detection off the parabola of the ones before it starts a new flight (a bounce
            # the prediction did not foresee, a kick by a neighbour)
            f_last = t.frames[-1]
            px, py = self._parabola(t, f_last, m - 1, skip_last=True)
            if math.hypot(t.x[-1] - px, t.y[-1] - py) > _FLIGHT_BREAK_PX:
                self._flight[t.pid] = len(t.frames) - 1
                m = 1
        if m < 3 or not self._accel_known:
            return t.predict(i, self.accel)
        return self._parabola(t, i, m)

    def _parabola(self, t, i, m, skip_last=False):
        """Least-squares free-flight position at frame ``i`` from ``m`` detections (the last ones,
        or the ones before the last).

        ``z - a tau^2 / 2`` is linear in ``tau = frame - i``: its value at ``tau = 0`` by least
        squares, written out in sums (this runs twice per ball and frame).
        """
        end = len(t.frames) - 1 if skip_last else len(t.frames)
        ax, ay = self.accel
        st = stt = sx = sy = stx = sty = 0.0
        fr, xs, ys = t.frames, t.x, t.y
        for k in range(end - m, end):
            u = fr[k] - i
            h = 0.5 * u * u
            zx = xs[k] - ax * h
            zy = ys[k] - ay * h
            st += u
            stt += u * u
            sx += zx
            sy += zy
            stx += u * zx
            sty += u * zy
        det = m * stt - st * st
        # intercept of the line through (u, z): (stt sz - st stz) / det
        return (stt * sx - st * stx) / det, (stt * sy - st * sty) / det

    def _refit_early(self, t):
        """Fit a shaded track's first frames again, backwards, as its later frames are fitted
        (see ``_REFIT_EARLY``); a frame whose refit fails or moves implausibly keeps its fit."""
        frames = self._early.pop(t.pid, {})
        par = t.params
        if par is None or t.model != "shaded" or not self.refine:
            return
        r = t.radius  # anchored now
        for j in range(len(t.frames) - 2, -1, -1):
            fr = frames.get(t.frames[j])
            if fr is None:
                break
            x, y = t.x[j], t.y[j]
            sec = self._edge_sectors(fr, x, y, r, t.model)
            o, p2 = self._fit(fr, np.array([[x, y, r, t.s]]), 0.5 * r + 1.0, model=t.model,
                              r_range=_TRACKED_R_RANGE, fix_radius=True, init=par[None, :].copy(),
                              with_params=True, sectors=sec, lower_rim=self._rim_only_below(t))
            row = o[0]
            if row[9] != OK or self._below_plate(row[0], row[1], r) or math.hypot(row[0] - x, row[1] - y) > 0.25 * r:
                continue  # keep the first fit; the next (earlier) frame starts from the last good shading
            t.x[j], t.y[j], t.r[j] = float(row[0]), float(row[1]), float(row[2])
            self._sec_used[t.pid][j] = sec is not None
            par = p2[0]
            self.n_refits += 1
        self._measure_sensitivity(t, frames)

    def _measure_sensitivity(self, t, frames):
        """Shift of a shaded track's fitted centre per pixel of held radius (see ``_SENS_FRAMES``),
        from its latest stored frames fitted on rim sectors; none if too few were."""
        r = t.radius
        par = t.params
        if par is None:
            return
        ds = []
        for j in range(len(t.frames) - 1, -1, -1):
            fr = frames.get(t.frames[j])
            if fr is None or not self._sec_used[t.pid][j]:
                continue
            x, y = t.x[j], t.y[j]
            sec = self._edge_sectors(fr, x, y, r, t.model)
            if sec is None:
                continue
            cs = []
            for dr in (-_SENS_DR, _SENS_DR):
                o = self._fit(fr, np.array([[x, y, r + dr, t.s]]), 0.5 * r + 1.0, model=t.model,
                              r_range=_TRACKED_R_RANGE, fix_radius=True, init=par[None, :].copy(),
                              sectors=sec, lower_rim=self._rim_only_below(t))[0]
                if o[9] != OK:
                    break
                cs.append(o[:2])
            if len(cs) == 2:
                ds.append((cs[1] - cs[0]) / (2.0 * _SENS_DR))
            if len(ds) >= _SENS_FRAMES:
                break
        if len(ds) >= _SENS_MIN:
            d = np.median(np.array(ds), axis=0)
            self._r_sens[t.pid] = (float(d[0]), float(d[1]))

    def _check_radius_by_contact(self, t):
        """Hold a shaded track's radius to what its bounces say and move its centres with it
        (:mod:`tracking.contact`): only the detections fitted on rim sectors move."""
        if t.pid in self._contact_done:
            return
        self._contact_done.add(t.pid)
        sens = self._r_sens.get(t.pid)
        if sens is None or self.plate is None or not self._accel_known or len(t.r) < 5:
            return
        r = t.radius
        heights = contact_heights(t.frames, t.x, t.y, self.plate, self.accel, r)
        d = radius_correction(heights, r, sens, self.plate)
        if d is None:
            return
        used = self._sec_used.get(t.pid, [])
        for j in range(len(t.frames)):
            if j < len(used) and used[j]:
                t.x[j] += d * sens[0]
                t.y[j] += d * sens[1]
            if abs(t.r[j] - r) < 1e-9:
                t.r[j] = r + d
        t._r_anchor = r + d
        self.n_contact_fixes += 1

    # -- main loop -----------------------------------------------------------
    def step(self, frame: np.ndarray, i: int) -> None:
        """Process frame ``i``."""
        if isinstance(self.plate, str):
            self.plate = find_plate_line(frame, bit_depth=self.bits)
        if self._fixed_accel is None and i % 20 == 0:
            a = estimate_accel(self.active + self.finished[-4:])
            if a is not None:
                self.accel = a
                self._accel_known = True
        if self.active:
            preds = []
            bounced = []
            shapes = []
            speeds = []
            for t in self.active:
                px, py = self._predict(t, i)
                pyb = _bounce(self.plate, px, py, t.radius)
                bounced.append(pyb != py)
                preds.append((px, pyb, t.radius, t.s))
                vx, vy = t.velocity(self.accel)
                k = i - t.frames[-1]
                speeds.append(math.hypot(vx + self.accel[0] * k, vy + self.accel[1] * k))
                shapes.append(_fit_shape(t, self.model_fix_r, speeds[-1]))
            preds = np.array(preds)
            out = np.full((len(preds), N_FIT), np.nan)
            out[:, 9] = -1
            params = [None] * len(preds)
            secs = [None] * len(preds)
            if self.refine:
                for k, (t, p) in enumerate(zip(self.active, preds)):
                    fixed, r_range, blurred = shapes[k]
                    # a silhouette is fitted from a cold start (_COLD_FLAT), a shaded ball warm
                    init = None if t.params is None or (_COLD_FLAT and t.model == "flat") \
                        else t.params[None, :].copy()
                    if blurred:
                        # a streak has a second, sharper fit at either end: start a
                        # blurred ball with an edge as wide as the smear
                        p = p.copy()
                        p[3] = max(p[3], _BLUR_S_FRAC * speeds[k])
                        if init is not None:
                            init[0, 3] = max(init[0, 3], p[3])
                    sec = secs[k] = self._track_sectors(frame, t, p, i)
                    warm = init
                    # thinned pixels only for a start near the answer: not at or just after a bounce
                    steady = (not bounced[k] and t.uncertain == 0
                              and self._rms_frac.get(t.pid, 1.0) < _THIN_MAX_RMS_FRAC)
                    if sec is not None and len(t.frames) < 5:
                        init = None
                    thin = init is not None and steady
                    shift = (_STEADY_SHIFT_FRAC if thin else 0.5) * p[2] + 1.0
                    lower = self._rim_only_below(t)
                    o, par = self._fit(frame, p[None, :], max_shift=shift, model=t.model, r_range=r_range,
                                       fix_radius=fixed, init=init, with_params=True, sectors=sec,
                                       thin=_THIN_PX if thin else None,
                                       take=thin and self._passes.get(t.pid, 99) <= _TAKE_AFTER_PASSES,
                                       lower_rim=lower)
                    if o[0, 9] != OK and init is not None:  # the warm start misled it: cold start
                        o, par = self._fit(frame, p[None, :], max_shift=0.5 * p[2] + 1.0, model=t.model,
                                           r_range=r_range, fix_radius=fixed, with_params=True,
                                           sectors=sec, lower_rim=lower)
                    if o[0, 9] != OK and sec is not None:  # the part of the rim was not enough: all of it
                        sec = secs[k] = None
                        o, par = self._fit(frame, p[None, :], max_shift=0.5 * p[2] + 1.0, model=t.model,
                                           r_range=r_range, fix_radius=fixed, init=warm, with_params=True,
                                           lower_rim=lower)
                    if lower and fixed and o[0, 9] == OK and t.pid not in self._mirror:
                        self._judge_mirror(frame, t, o[0], par[0], sec)
                    out[k] = o[0]
                    params[k] = par[0]
            for t, p, row, b, par, shape, sec in zip(self.active, preds, out, bounced, params, shapes, secs):
                r_hi = shape[1][1] - 1.0
                good = (row[9] == OK and -0.15 * p[2] - 0.5 < row[2] - p[2] < r_hi * p[2] + 0.5
                        and math.hypot(row[0] - p[0], row[1] - p[1]) < 0.5 * p[2] + 1.0)
                if b:
                    t.uncertain = 2  # this frame and the next: the velocity changed
                    # the new flight starts after this frame: its exposure may straddle the contact
                    self._flight[t.pid] = len(t.frames) + 1
                if not good or t.uncertain > 0:
                    alt = self._search_window(frame, t, p[0], p[1], i, sec)
                    # a new track's own fit is trusted unless clearly worse; after a
                    # bounce the prediction is not, and the better fit wins
                    gain = _ALT_GAIN if len(t.frames) < 5 else 1.0
                    if alt is not None and len(t.frames) >= 2 and not self._along_ok(alt[0], p):
                        alt = None  # a bounce turns the motion normal to the plate, not along it
                    if not good:
                        row, par = (None, None) if alt is None else alt[:2]
                    elif alt is not None and self._alt_better(frame, t, p, row, par, alt, gain):
                        row, par = alt[0], alt[1]  # the fit that explains the pixels clearly better
                t.uncertain = max(0, t.uncertain - 1)
                if row is not None and _off_frame(row, frame.shape):
                    row = None  # the ball has (nearly) left the view: no centre to measure
                if row is not None:
                    # a streak's fitted radius is not the ball's: keep the known one
                    # Python floats (the same values): the per-frame arithmetic on them (prediction,
                    # velocity) is several times cheaper than on numpy scalars
                    t.add(i, float(row[0]), float(row[1]), t.radius if shape[2] and len(t.r) >= 5 else float(row[2]))
                    self._sec_used.setdefault(t.pid, []).append(sec is not None)
                    if self.refine:
                        t.s = float(row[3])
                        t.bg = float(row[4])
                        self._rms_frac[t.pid] = float(row[6] / row[10]) if row[10] > 0 else 1.0
                        self._passes[t.pid] = int(row[8])
                    t.params = par
                else:
                    t.params = None
            still = []
            for t in self.active:
                if t.frames[-1] != i:
                    t.misses += 1
                if t.pid in self._early:
                    if t.frames[-1] == i:
                        self._early[t.pid][i] = _window_copy(frame, t.x[-1], t.y[-1], t.r[-1])
                    if len(t.frames) >= _REFIT_EARLY:
                        self._refit_early(t)
                (self.finished if t.misses > self.max_gap else still).append(t)
                if t.misses > self.max_gap:
                    self._early.pop(t.pid, None)
            self.active = still
            self._drop_duplicates()
        if (not self.active) or (i - self._last_scan >= self.rescan_every
                                 and len(self.active) < self.max_balls):
            self._scan(frame, i)

    def _inner_frac(self, model):
        """Inner edge of the fitted band (fraction of the radius): the one given, else 0.6 for a
        shaded ball (its highlight left out) and 0.5 for a silhouette."""
        return self.inner_frac if self.inner_frac is not None else (0.6 if model == "shaded" else 0.5)

    def _alt_better(self, frame, t, p, row, par, alt, gain):
        """Does the window search's fit ``alt`` (row, params, start) explain the ball better than
        the predicted one (``row``, ``par``, started at ``p``)?  Judged on the same pixels, unweighted
        (:func:`tracking.fit_compare.common_rms`): each fit's own rms is over its own band and
        robust weights, and a silhouette's fit caught beside the ball (just after a bounce, the
        prediction still at the plate) can show the lower one.  A shaded ball keeps the fits' own
        rms: its fits leave out what the model does not describe (rim sectors without an edge, the
        plate mirrored in its lower half), which the common pixels would put back (in 5 % sensor
        noise that picked a fit 18 px off)."""
        a_row, a_par, a_start = alt
        ra, rb = row[6], a_row[6]
        if par is not None and a_par is not None and t.model == "flat":
            ca, cb, n = common_rms(frame, par, p[:2], a_par, a_start, scale=self.scale, plate_line=self.plate,
                                   inner_frac=self._inner_frac("flat"), outer_px=_OUTER_PX + max(par[3], a_par[3]))
            if n > 0:
                ra, rb = ca, cb
        return rb < gain * ra

    def _drop_duplicates(self):
        """Two tracks that converged on the same ball: keep the older."""
        if len(self.active) < 2:
            return
        keep = []
        for t in sorted(self.active, key=lambda t: t.pid):
            if any(abs(t.x[-1] - k.x[-1]) < 0.5 * t.radius and abs(t.y[-1] - k.y[-1]) < 0.5 * t.radius
                   and k.frames[-1] == t.frames[-1] for k in keep):
                self.finished.append(t)
                self._early.pop(t.pid, None)
                continue
            keep.append(t)
        self.active = keep

    def tracks(self, min_length: int = 5) -> list[Track]:
        """Tracks after removing short ones and mirror images."""
        all_t = [t for t in self.finished + self.active if len(t.frames) >= min_length]
        for t in all_t:
            if t.model == "shaded" and self.refine:
                self._check_radius_by_contact(t)
        if self.plate is not None:
            all_t = [t for t in all_t
                     if np.median(np.asarray(t.y) - _plate_y(self.plate, np.asarray(t.x))) < 0]
        return remove_mirror_tracks(all_t)


def remove_mirror_tracks(tracks: list[Track]) -> list[Track]:
    """Drop tracks that are mirror images of another (below it, same x, opposite vertical motion)."""
    out = []
    for t in tracks:
        ft = np.asarray(t.frames)
        mirrored = False
        for o in tracks:
            if o is t:
                continue
            fo = np.asarray(o.frames)
            common, it, io = np.intersect1d(ft, fo, return_indices=True)
            if len(common) < 5:
                continue
            xt, yt = np.asarray(t.x)[it], np.asarray(t.y)[it]
            xo, yo = np.asarray(o.x)[io], np.asarray(o.y)[io]
            if np.median(np.abs(xt - xo)) > 0.5 * t.radius or not np.all(yt > yo):
                continue
            dyt, dyo = np.diff(yt), np.diff(yo)
            moving = np.abs(dyo) > 0.05
            if moving.sum() >= 3 and np.mean(np.sign(dyt[moving]) == -np.sign(dyo[moving])) > 0.8:
                mirrored = True
                break
        if not mirrored:
            out.append(t)
    return out


def flight_segments(frames: np.ndarray, y: np.ndarray, min_len: int = 6):
    """Split a track into flights between bounces: index ranges [a, b) of consecutive frames.

    A bounce is where the vertical velocity turns from downwards (+y) to
    upwards within a frame, or where frames are missing.
    """
    n = len(frames)
    cuts = [0]
    for k in range(1, n - 1):
        if frames[k + 1] - frames[k] != 1 or frames[k] - frames[k - 1] != 1:
            cuts.append(k + 1 if frames[k + 1] - frames[k] != 1 else k)
            continue
        if y[k] - y[k - 1] > 0 and y[k + 1] - y[k] < 0:
            cuts.append(k + 1)  # k is the last frame before the bounce; k+1 starts the next flight
    cuts.append(n)
    segs = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        # keep clear of the bounce frame itself
        if b - a >= min_len:
            segs.append((a, b))
    return segs


def estimate_roll(tracks: list[Track], fps: float | None = None):
    """Camera roll and gravity in the image from the flights' parabolas.

    Each flight (between bounces) of each track is fitted with quadratics in
    time for x and y; the accelerations, weighted by flight length cubed (their
    precision), give the gravity vector in the image.  With y down, an upright
    camera sees ``(0, +g)``; the roll is the angle of the measured vector from
    that, counter-clockwise in the picture positive.

    Returns
    -------
    dict with ``roll_deg``, ``g_px_per_frame2`` (magnitude), ``n_flights``;
    ``g_px_s2`` if ``fps`` is given.  None if no flight is long enough.
    """
    acc = np.zeros(2)
    wsum = 0.0
    n = 0
    for t in tracks:
        f = np.asarray(t.frames, float)
        x = np.asarray(t.x)
        y = np.asarray(t.y)
        for a, b in flight_segments(np.asarray(t.frames), y):
            # drop the first and last point: they may straddle a bounce
            ff, xx, yy = f[a + 1:b - 1], x[a + 1:b - 1], y[a + 1:b - 1]
            if len(ff) < 6:
                continue
            tt = ff - ff.mean()
            cx = np.polyfit(tt, xx, 2)
            cy = np.polyfit(tt, yy, 2)
            w = len(ff) ** 3
            acc += w * 2.0 * np.array([cx[0], cy[0]])
            wsum += w
            n += 1
    if n == 0:
        return None
    ax, ay = acc / wsum
    # picture rotated counter-clockwise by roll: gravity (0, +g) in y-down pixels turns to
    # (g sin(roll), g cos(roll)) ... with y down a counter-clockwise turn maps (0, 1) to (sin, cos)
    roll = math.degrees(math.atan2(ax, ay))
    g = math.hypot(ax, ay)
    res = {"roll_deg": roll, "g_px_per_frame2": g, "n_flights": n}
    if fps:
        res["g_px_s2"] = g * fps * fps
    return res


__all__ = ["DropTracker", "remove_mirror_tracks", "estimate_roll", "flight_segments"]
