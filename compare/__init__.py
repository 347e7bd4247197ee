"""ballmill: compare -- where simulation and experiment meet.

One concept per module (import the module you need; this package imports nothing heavy):

``compare.camera``     ChamberCamera (sim frame <-> image pixels, orthographic or pinhole, roll) and
                       fit_camera_from_image (drum rim and rotor hub circles in a frame)
``compare.geometry``   MillGeometry: drum, hub, blades and rotor angle, as the views need them
``compare.observe``    visible_balls / observe_trajectories: which simulated balls the camera sees
``compare.metrics``    W1, KS, JS distances with bootstrap intervals and null levels (samples and
                       histograms); re-exports occupancy maps and the steady-state series
``compare.occupancy``  occupancy maps of the drum cross-section and their distance
``compare.steady``     speeds along tracks, median speed per frame, 3-point median filter, steady state
``compare.motion``     compare_motion: simulated vs tracked balls in the camera's view, JSON-ready
``compare.replay``     replay_drop: a tracked drop re-played with a restitution curve, residuals
``compare.report``     write_report: Markdown with PNG plots
``compare.recording``  write_recording and log_* helpers: the rerun .rrd (the only rerun user)
``compare.frames``     iter_frames / read_frame: video files and frame folders
``compare.pipeline``   compare(): the function behind ``ballmill compare``
"""
