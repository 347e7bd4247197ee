"""Missed balls of chamber tracking (front-lit view), sorted by cause.

Run: .venv/bin/python benchmarks/track_chamber_misses.py CLIP [CLIP ...] [--frames N] [--list]

A CLIP is a rendered chamber clip (a folder with ``truth.json`` and ``truth_tracks.csv``).
Each clip is tracked as ``track(mode="chamber")`` does it, with the tracker's stages
recorded on the way (the linker's detections, the band fits kept from the tracks'
predictions, the highlight peaks, the balls shown by their highlight and why the others
were dropped); the tracks are checked to be the ones ``track`` gives.  A ball at least
60 % visible that ``track_chamber.score`` matches to no detection is a miss; each gets
one cause, the first that fits:

``shared``
    A detection matched to another ball stands for this one too (one detection for two
    balls): it lies within half a radius of this ball (the score gave it to a ball
    hidden behind, nearer its centre), or within a radius of it and more than a quarter
    radius off the other.
``pulled``
    The nearest detection is 0.5-1 radius off and matched to no other ball: the fit
    was drawn away (``pull`` says towards what: the nearest neighbour, a blade, the
    drum's rim, the shadow side, the linker; see ``pull_cos``).
``first_frames``
    No detection within a radius, in the clip's first ``--first`` frames (before the
    front-lit levels are learned and the tracks have velocities).
``blade``
    No detection, a blade's outline within a radius of the ball's (in front or behind).
``rim``
    No detection, the drum's rim within a radius of the ball's outline.
``cluster``
    No detection, at least three other balls within 2.2 radii.
``other``
    Everything else.

For the misses without a detection, ``stage`` says where the ball was lost:
``linked_short`` (a detection was made but its track is shorter than five frames),
``merged`` (a fit near the ball was dropped as a second fit of one ball or by the drum mask),
``no_peak`` (no highlight peak near where its highlight should be: ``peak_why`` tells
whether the top-hat there was below the level or a brighter peak nearby shadowed it),
``claimed`` (its highlight lay within 0.6 radii of a ball already found),
``signature`` / ``ring`` / ``lighter`` (the ring statistics of
:func:`tracking.chamber_front.highlight_balls`), ``greedy`` (a brighter highlight's ball
too near), ``spot`` / ``inner`` (the checks of a ball shown by its highlight alone in
:func:`tracking.chamber_front.front_centres`), ``track_fit`` (a track predicted there,
its fit rejected: ``fit_why`` lists the tests it failed) or ``unknown``.  ``hl_ratio`` is the highlight signature at the true centre over the least the
tracker takes from a ball (below 1: the ball lies in a shadow, its highlight dimmed).

Prints per clip the counts by cause and by stage; ``--list`` also prints every miss with
its visible fraction, nearest neighbour [radii], distance to the rim [radii] and frame.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json
import math
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from track_chamber import clip_parser, match_frame  # noqa: E402  (the score's matching, one definition)

#: A detection matched to another ball, within a radius of a missed one, stands for both if it is
#: more than this many radii off its own ball (else it is that ball's alone).
_SHARED_OFF = 0.25
CAUSES = ("shared", "pulled", "first_frames", "blade", "rim", "cluster", "other")


class Recorder:
    """Per-frame records of the tracker's stages (installed on the modules while tracking)."""

    def __init__(self):
        self.frame = -1
        self.rec = defaultdict(lambda: defaultdict(list))
        self._undo = []

    def put(self, key, value):
        self.rec[self.frame][key].append(value)

    def _patch(self, obj, name, new):
        self._undo.append((obj, name, getattr(obj, name)))
        setattr(obj, name, new)

    def install(self):
        from tracking import chamber, chamber_front
        from tracking.link import Linker

        rec = self
        step0, motion0, fit0, front0 = (Linker.step, Linker.motion, chamber.ChamberTracker._fit_fast,
                                        chamber.ChamberTracker._front_balls)
        hb0, pk0, fc0 = chamber_front.highlight_balls, chamber_front.highlight_peaks, chamber_front.front_centres

        def step(self_, frame, det, motion=None):
            rec.put("link", np.asarray(det)[:, :2].copy())
            return step0(self_, frame, det, motion)

        def motion(self_, frame):
            m = motion0(self_, frame)
            rec.put("pred", m[0].copy())
            return m

        def fit_fast(self_, frame, starts, others=None, cold=True, front=True, **kw):
            out = fit0(self_, frame, starts, others=others, cold=cold, front=front, **kw)
            rad = kw.get("radii")
            good = self_._good_fast(out) if rad is None else self_._good_fast(out, rad)
            rec.put("fit", (starts[:, :2].copy(), out.copy(), good))
            return out

        def front_balls(self_, frame, frame8, found, rms):
            rec.put("band", found[:, :2].copy())
            rec.tracker = self_
            f2, r2 = front0(self_, frame, frame8, found, rms)
            rec.put("front_out", f2[:, :2].copy())
            return f2, r2

        def peaks(frame8, r_px, **kw):
            p = pk0(frame8, r_px, **kw)
            rec.put("peaks", p.copy())
            rec.put("peak_level", kw.get("min_level"))
            return p

        def hb(frame, frame8, claims, r_px, hl_off, levels, **kw):
            c = hb0(frame, frame8, claims, r_px, hl_off, levels, **kw)
            rec.put("hb_args", (np.asarray(claims, float).reshape(-1, 2).copy(), np.asarray(hl_off, float).copy(),
                                dict(levels), kw))
            rec.put("hb", c.copy())
            return c

        def fc(*a, **kw):
            res = fc0(*a, **kw)
            rec.put("fc", res[0].copy())
            return res

        self._patch(Linker, "step", step)
        self._patch(Linker, "motion", motion)
        self._patch(chamber.ChamberTracker, "_fit_fast", fit_fast)
        self._patch(chamber.ChamberTracker, "_front_balls", front_balls)
        self._patch(chamber_front, "highlight_peaks", peaks)
        self._patch(chamber_front, "highlight_balls", hb)
        self._patch(chamber_front, "front_centres", fc)

    def uninstall(self):
        for obj, name, old in reversed(self._undo):
            setattr(obj, name, old)
        self._undo = []


def run_recorded(video, max_frames):
    """Track ``video`` as :func:`tracking.track.track` does, recording the stages.

    Returns the tracks table, the recorder, the tracker and the frames (uint8 or as read).
    """
    from tracking.chamber import ChamberTracker
    from tracking.track import tracks_table
    from tracking.video import open_video

    rec = Recorder()
    rec.install()
    frames = []
    try:
        with open_video(video) as rd:
            info = rd.info
            tr = ChamberTracker(bit_depth=info.bit_depth, r_min_px=3.0, r_max_px=80.0, drum="auto",
                                inner_frac=0.6)
            for i, frame in rd:
                if i >= max_frames:
                    break
                rec.frame = i
                frames.append(np.array(frame, copy=True))
                tr.step(frame, i)
                if i + 1 >= max_frames:
                    break
        df = tracks_table(tr.tracks(min_length=5), info.fps, info.height_px, None, filled_column=True)
    finally:
        rec.uninstall()
    return df, rec, tr, frames


def _blade_rects(truth_json, t_s):
    """Blades at time ``t_s``: rows (cos, sin, half thickness, root, tip, x_lo, x_hi) [m]."""
    g = truth_json["geometry"]
    if not g.get("n_blades"):
        return np.zeros((0, 7))
    omega = 2 * math.pi * g["rpm"] / 60.0
    hb = 0.5 * g["blade_thickness_m"]
    root = math.sqrt(max(g["hub_radius_m"] ** 2 - hb * hb, 0.0))
    rows = []
    for a0, xl, xh in zip(g["blade_angle0_rad"], g["blade_x_lo_m"], g["blade_x_hi_m"]):
        th = a0 + omega * t_s  # ramp_s 0: constant speed (the clips here)
        rows.append((math.cos(th), math.sin(th), hb, root, g["tip_radius_m"], xl, xh))
    return np.array(rows)


def _blade_gap(blades, y, z, x, r_m):
    """Distance [m] from a ball's outline to the nearest blade's outline in the wall plane (< 0:
    overlapping), whether that blade is in front of the ball, and the direction to it (image, unit)."""
    best, front, u = np.inf, False, (0.0, 0.0)
    for c, s, hb, root, tip, xl, xh in blades:
        sw = y * c + z * s
        ww = -y * s + z * c
        ds = max(root - sw, 0.0, sw - tip)
        dw = max(abs(ww) - hb, 0.0)
        d = math.hypot(ds, dw) - r_m
        if d < best:
            # nearest point of the blade strip, in world (y, z), then in the image (x right = +y, y down = -z)
            sp = min(max(sw, root), tip)
            wp = min(max(ww, -hb), hb)
            py, pz = sp * c - wp * s, sp * s + wp * c
            vy, vz = py - y, pz - z
            n = math.hypot(vy, vz)
            best, front, u = d, 0.5 * (xl + xh) > x, ((vy / n, -vz / n) if n > 0 else (0.0, 0.0))
    return best, front, u


def matches(df, truth):
    """Per frame: the score's assignment; returns dict frame -> (true ids, det index, truth rows, det rows)."""
    r = float(truth["r_px"].median())
    out = {}
    for f, tg in truth.groupby("frame"):
        dg = df[df["frame"] == f]
        txy = tg[["x_px", "y_px"]].to_numpy()
        dxy = dg[["x_px", "y_px"]].to_numpy()
        match_of = -np.ones(len(tg), int)
        if len(dg):
            _, ri, ci = match_frame(txy, dxy, r)
            match_of[ri] = ci
        out[f] = (tg, dxy, match_of, dg)
    return out


def detection_kind(k, txy, dxy, match_of, r):
    """Whether the missed true ball ``k`` has a detection ``"shared"`` with another ball, one
    ``"pulled"`` off it (0.5-1 radius, matched to no ball) or ``"none"`` within a radius.

    ``txy`` (n, 2) true centres, ``dxy`` (m, 2) detections [px], ``match_of`` (n,) the detection
    each true ball is matched to (-1: none), ``r`` the radius [px].  Returns the kind and the
    ball the nearest detection is matched to (-1: none).
    """
    if len(dxy) == 0:
        return "none", -1
    d = np.hypot(dxy[:, 0] - txy[k, 0], dxy[:, 1] - txy[k, 1])
    j = int(np.argmin(d))
    owner = np.nonzero(match_of == j)[0]
    other = int(owner[0]) if len(owner) else -1
    if other >= 0:
        # matched to another ball, and this one's too: within half a radius of it (the score gave
        # it to a ball hidden behind, nearer its centre), or between the two (off its own ball)
        own = np.hypot(*(dxy[j] - txy[other])) / r
        if d[j] < 0.5 * r or (d[j] < r and own > _SHARED_OFF):
            return "shared", other
        return "none", other
    return ("pulled" if d[j] < r else "none"), -1


def _nearest(xy, pts):
    if pts is None or len(pts) == 0:
        return np.inf, -1
    d = np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1])
    j = int(np.argmin(d))
    return float(d[j]), j


def _cat(lst):
    lst = [np.asarray(a).reshape(-1, 2) for a in lst if a is not None and len(np.asarray(a))]
    return np.vstack(lst) if lst else np.zeros((0, 2))


def _fit_why(tr, row, good, frame):
    """The tests of ``ChamberTracker._good_fast`` (and the highlight's) a fast fit row fails."""
    from tracking import chamber as ch
    from tracking.chamber_fit import COL, OK
    from tracking.chamber_highlight import highlight_signature_centroid

    why = []
    if row[COL["status"]] != OK:
        why.append(f"status{int(row[COL['status']])}")
    if not ch._GAIN_RANGE[0] < row[COL["gain"]] < ch._GAIN_RANGE[1]:
        why.append(f"gain{row[COL['gain']]:.2f}")
    if not row[COL["rms"]] < tr._rms_spread * row[COL["spread"]]:
        why.append(f"rms/spread{row[COL['rms']] / max(row[COL['spread']], 1e-12):.2f}")
    if not row[COL["n_pix"]] + row[COL["n_front"]] > ch._MIN_PIX_FRAC * tr._band_pix:
        why.append(f"npix{(row[COL['n_pix']] + row[COL['n_front']]) / tr._band_pix:.2f}")
    if tr.fast_rms_lim is not None and not row[COL["rms"]] < tr.fast_rms_lim:
        why.append(f"rms{row[COL['rms']] / tr.fast_rms_lim:.2f}lim")
    if not why:
        # passed _good_fast: dropped by the highlight tests (_lit)
        z, hc = highlight_signature_centroid(frame, row[None, :2], tr.r, scale=tr.scale)
        why.append(f"highlight sig {z[0]:.3f} (min {tr._hl_min:.3f})")
        if tr._hl_off is not None:
            why.append(f"off {np.hypot(*(hc[0] - row[:2] - tr._hl_off)):.2f} px")
    return "+".join(why)


def _hb_stage(frame, frame8, xy_true, r, args, tr):
    """Which test of ``highlight_balls`` drops the ball at ``xy_true`` (its highlight at the offset)."""
    from tracking import chamber_front as cf
    from tracking.chamber_highlight import highlight_centroid

    claims, hl_off, levels, kw = args
    scale, min_sig = kw["scale"], kw["min_signature"]
    want = xy_true + hl_off
    pk = cf.highlight_peaks(frame8, r, min_level=levels["peak_level"], mask=kw.get("mask"))
    d, j = _nearest(want, pk)
    if d > 0.35 * r:
        th, k = cf._tophat(frame8, r, 0.45)
        xi, yi = int(round(want[0])), int(round(want[1]))
        h, w = th.shape
        if not (3 <= xi < w - 3 and 3 <= yi < h - 3):
            return "no_peak", "outside"
        top = float(th[yi - 2:yi + 3, xi - 2:xi + 3].max())
        if top < levels["peak_level"]:
            return "no_peak", f"tophat {top:.0f} < level {levels['peak_level']:.1f}"
        return "no_peak", f"tophat {top:.0f} shadowed (nearest peak {d / r:.2f} r)"
    p = pk[j]
    lim2 = (0.6 * r) ** 2
    dc, _ = _nearest(p, claims)
    if dc * dc <= lim2:
        return "claimed", f"peak {dc / r:.2f} r from a claim"
    hc = highlight_centroid(frame, p[None, :], cf._SPOT_FRAC * r / 0.45, scale=scale)[0]
    if not np.isfinite(hc).all():
        return "claimed", "no centroid"
    c = hc - hl_off
    dc, _ = _nearest(c, claims)
    if dc * dc <= lim2:
        return "claimed", f"centre {dc / r:.2f} r from a claim"
    z, ring = cf.signature_and_ring(frame, c[None, :], r, scale=scale, q=cf._RING_Q)
    if not z[0] >= min_sig:
        return "signature", f"sig {z[0]:.3f} < {min_sig:.3f}"
    if not ring[0] <= levels["ring_max"]:
        ring_med = levels.get("ring_med", levels["ring_max"])
        out = cf.ring_level(frame, c[None, :], r, scale=scale, inner_frac=1.0 + cf._OUT_IN_PX / r,
                            ring_frac=1.0 + cf._OUT_OUT_PX / r, q=0.5)
        if not ring[0] <= ring_med + cf._LIGHTER * (out[0] - ring_med):
            return "lighter", f"ring {ring[0]:.3f} > max {levels['ring_max']:.3f}, out {out[0]:.3f}"
    return "greedy", f"centre {np.hypot(*(c - xy_true)) / r:.2f} r from truth"


def classify(clip: Path, n_frames: int, first: int = 2):
    from tracking.track import track

    tj = json.loads((clip / "truth.json").read_text())
    video = clip / tj["video"]
    truth = pd.read_csv(clip / "truth_tracks.csv")
    truth = truth[truth.frame < n_frames]
    df, rec, tr, frames = run_recorded(video, n_frames)
    ref = track(video, mode="chamber", max_frames=n_frames, progress=False)
    same = ref.reset_index(drop=True).equals(df.reset_index(drop=True))
    r = float(truth["r_px"].median())
    S = tj["px_per_m"]
    cx, cy = tj["camera"]["centre_px"]
    rim_px = tj["geometry"]["drum_radius_m"] * S
    arc = tr._arc
    track_len = df.groupby("particle").size()
    rows = []
    m = matches(df, truth)
    from tracking.chamber_highlight import highlight_signature
    from tracking.detect import to_uint8

    for f, (tg, dxy, match_of, dg) in m.items():
        vis = tg["visible_fraction"].to_numpy()
        txy = tg[["x_px", "y_px"]].to_numpy()
        R = rec.rec[f]
        blades = _blade_rects(tj, tj["t0_s"] + f / tj["fps"])
        for k in np.nonzero((vis >= 0.6) & (match_of < 0))[0]:
            me = txy[k]
            dn = np.hypot(*(txy - me).T) / r
            dn[k] = np.inf
            nn = float(dn.min())
            n_close = int((dn < 2.2).sum())
            rho = math.hypot(me[0] - cx, me[1] - cy)
            rim_r = (rim_px - rho) / r - 1.0  # gap between the ball's outline and the rim [radii]
            y_m, z_m, x_m = tg["y_m"].iloc[k], tg["z_m"].iloc[k], tg["x_m"].iloc[k]
            bg, bfront, bu = _blade_gap(blades, y_m, z_m, x_m, tj["radius_m"])
            blade_r = bg * S / r
            d_det, j = _nearest(me, dxy)
            # the highlight at the true centre against the least the tracker takes (below 1: in shadow)
            hl = float(highlight_signature(frames[f], me[None, :], tr.r, scale=tr.scale)[0] / tr._hl_min) \
                if tr._hl_min else np.nan
            row = dict(clip=clip.name, frame=int(f), true=int(tg["particle"].iloc[k]), vis=float(vis[k]), nn_r=nn,
                       n_close=n_close, rim_r=rim_r, blade_r=blade_r, blade_front=bfront, det_r=d_det / r,
                       hl_ratio=hl, stage="", why="", pull="", pull_cos=np.nan)
            kind, other = detection_kind(k, txy, dxy, match_of, r)
            if kind == "shared":
                own = np.hypot(*(dxy[j] - txy[other])) / r
                row["cause"] = "shared"
                row["why"] = (f"det {own:.2f} r from its ball, that {dn[other]:.2f} r away, vis {vis[other]:.2f}")
            elif kind == "pulled":
                row["cause"] = "pulled"
                v = (dxy[j] - me) / max(d_det, 1e-9)
                # what lies in the direction the detection was drawn
                cand = {}
                o = int(np.argmin(dn))
                u = (txy[o] - me) / max(np.hypot(*(txy[o] - me)), 1e-9)
                cand["neighbour"] = (float(v @ u), nn)
                if np.isfinite(blade_r):
                    cand["blade"] = (float(v @ np.array(bu)), blade_r + 1.0)
                ur = np.array([me[0] - cx, me[1] - cy]) / max(rho, 1e-9)
                cand["rim"] = (float(v @ ur), rim_r + 1.0)
                if arc is not None:
                    ua = np.array(arc[:2], float) / max(np.hypot(*arc[:2]), 1e-12)
                    cand["shadow"] = (float(v @ ua), 1.0)
                # the nearest thing (distance in radii from the centre) the pull points at (cos > 0.5)
                near = [(dist, name, c) for name, (c, dist) in cand.items() if c > 0.5 and dist < 3.0]
                if near:
                    dist, name, c = min(near)
                    row["pull"], row["pull_cos"] = name, c
                else:
                    row["pull"] = "none"
                pid = int(dg["particle"].iloc[j])
                row["why"] = f"det track len {int(track_len[pid])}, filled {bool(dg['filled'].iloc[j])}"
            else:
                if f < first:
                    row["cause"] = "first_frames"
                elif blade_r < 1.0:
                    row["cause"] = "blade"
                elif rim_r < 1.0:
                    row["cause"] = "rim"
                elif n_close >= 3:
                    row["cause"] = "cluster"
                else:
                    row["cause"] = "other"
                # where it was lost
                dl, _ = _nearest(me, _cat(R.get("link", [])))
                db, _ = _nearest(me, _cat(R.get("front_out", [])))
                fits = R.get("fit", [])
                if dl < 0.5 * r:
                    row["stage"] = "linked_short"
                elif db < 0.5 * r:
                    row["stage"] = "merged"
                else:
                    # a track predicted here whose fit failed?
                    pred = _cat(R.get("pred", []))
                    dp, _ = _nearest(me, pred)
                    fit_why = ""
                    for st, out, good in fits:
                        ds = np.hypot(st[:, 0] - me[0], st[:, 1] - me[1])
                        if len(ds) and ds.min() < 0.6 * r:
                            q = int(np.argmin(ds))
                            moved = math.hypot(out[q, 0] - me[0], out[q, 1] - me[1]) / r
                            fit_why = f"{_fit_why(tr, out[q], bool(good[q]), frames[f])} (start {ds[q] / r:.2f} r, end {moved:.2f} r)"
                            break
                    if "hb_args" in R:
                        fr8 = to_uint8(frames[f], tr.bits)
                        stage, why = _hb_stage(frames[f], fr8, me, r, R["hb_args"][0], tr)
                        if stage == "greedy" and len(_cat(R.get("hb", []))) and \
                                _nearest(me, _cat(R.get("hb", [])))[0] < 0.5 * r:
                            stage, why = "spot_inner", "dropped in front_centres (spot / inner ring)"
                    else:
                        stage, why = "unknown", "no highlight pass this frame"
                    if dp < 0.6 * r and fit_why:
                        row["stage"] = "track_fit/" + stage
                        row["why"] = fit_why + " | " + why
                    else:
                        row["stage"] = stage
                        row["why"] = why + (f" | pred {dp / r:.2f} r" if np.isfinite(dp) else "")
            rows.append(row)
    return pd.DataFrame(rows), same


def main(argv=None):
    ap = clip_parser(__doc__)
    ap.add_argument("--first", type=int, default=2, help="frames counted as the clip's first")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--csv", type=Path, help="write every miss to this CSV")
    args = ap.parse_args(argv)
    allm = []
    for clip in args.clips:
        mi, same = classify(clip, args.frames, args.first)
        allm.append(mi)
        cc = Counter(mi["cause"]) if len(mi) else Counter()
        print(f"{clip.name}: {len(mi)} misses (tracks as track() gives: {same}): "
              + ", ".join(f"{c} {cc.get(c, 0)}" for c in CAUSES), flush=True)
        if len(mi):
            pulls = Counter(mi.loc[mi.cause == "pulled", "pull"])
            print("  pulled towards: " + ", ".join(f"{k} {v}" for k, v in pulls.most_common()))
            nod = mi.stage != ""
            st = Counter(mi.loc[nod, "stage"])
            print("  no detection, lost at: " + ", ".join(f"{k} {v}" for k, v in st.most_common()))
            dim = int((mi.loc[nod, "hl_ratio"] < 1.0).sum())
            print(f"  no detection, highlight at the true centre below the tracker's least (in shadow): {dim} "
                  f"of {int(nod.sum())}")
        if args.list and len(mi):
            with pd.option_context("display.width", 250, "display.max_rows", 500, "display.max_colwidth", 90):
                print(mi.drop(columns=["clip"]).round(2).to_string(index=False))
    if args.csv and allm:
        pd.concat(allm).to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
