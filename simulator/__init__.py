"""ballmill simulator: event-driven hard-sphere simulation of balls in boxes, drop tests and mills.

Public API
----------
``simulate(scene, out_dir, *, duration_s=None, overrides=None, progress=None, force=False) -> RunResult``
    Run a scene (TOML path or dict) and write its run folder.
``scene.load_scene(path_or_dict, overrides=None) -> Scene``
    Read and validate a scene.
``system.System``
    The engine's arrays with ``run_to``, ``snapshot``, ``energies`` (for notebooks and tests).

Modules: ``kinds`` (enums), ``predict`` (collision times), ``response`` (impulses),
``cells``, ``queue``, ``engine`` (the loop), ``system``, ``scene``, ``initial``,
``observers``, ``driver``, ``cli``; ``rotor_geometry``, ``rotor_predict`` and
``rotor_response`` (ball-rotor primitives, proven against a brute-force oracle, not yet
wired into the engine); ``povray`` (POV-Ray scene files of chosen frames); ``sweep`` and
``sweep_cli`` (parameter studies on Dask).
"""


def simulate(scene, out_dir, *, duration_s=None, overrides=None, progress=None, force=False):
    """Run ``scene`` and write ``out_dir``; see :func:`simulator.driver.simulate`."""
    from simulator.driver import simulate as _simulate

    return _simulate(scene, out_dir, duration_s=duration_s, overrides=overrides, progress=progress, force=force)


def load_scene(path_or_dict, overrides=None):
    """Read and validate a scene; see :func:`simulator.scene.load_scene`."""
    from simulator.scene import load_scene as _load

    return _load(path_or_dict, overrides)
