"""ballmill: data_samples — videos with exact ground truth, made by the toolkit itself.

Tracking and restitution can only be proven against videos whose truth is known exactly, so
this package renders them:

* :func:`data_samples.render.render_drop` — a ball dropped onto a plate, filmed from the side
  (analytic bounces with a constant or velocity-dependent normal restitution, oblique impacts
  with tangential restitution and spin), backlit or front-lit with the plate reflection;
* :func:`data_samples.render.render_chamber` — the mill seen along its axis through the
  transparent end wall, from any table of ball positions (simulator runs or
  :func:`data_samples.synthetic.chamber_tracks`), with blades and nearer balls occluding;
* :func:`data_samples.samples.sample_path` — small shipped samples with their truth.

Each render folder holds the video (or frame folder), ``truth.json``, ``truth_tracks.csv`` and
``video.json`` (the true frame rate). Modules: ``drop`` and ``drop_physics`` (drop tests),
``chamber`` and ``chamber_raster`` (chamber clips), ``raster`` (anti-aliased, motion-blurred
spheres), ``looks`` (backlight, plate, noise, vignetting), ``laws`` (restitution laws),
``drop_camera`` (physical frame to pixels, plate line, mirror), ``output`` (frame folders,
video files, staged output folders), ``checks`` (option validation),
``cli`` (``ballmill render``).
"""
