"""Scene files: the design.md box scene as written, overrides, and errors that name key, value and what is allowed."""

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ballmill
from restitution.curves import make_curve
from simulator.scene import load_scene, parse_override

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def base():
    return {
        "scene": {"type": "box", "duration_s": 0.5, "seed": 1},
        "balls": {"count": 200, "radius_m": 0.0025, "density_kg_m3": 7800.0, "speed_mps": 1.0},
        "box": {"size_m": [0.05, 0.05, 0.05], "periodic": True},
        "contact": {"ball_ball": {"e_n": 1.0, "e_t": 1.0}},
    }


def test_design_box_scene_is_accepted_as_written():
    sc = load_scene(SCENES / "box.toml")
    assert sc.type == "box" and sc.config["balls"]["count"] == 2000
    assert sc.config["box"]["packing_fraction"] == pytest.approx(2000 * 4 / 3 * 3.141592653589793 * 0.0025**3 / 1e-3)


def test_cli_runs_the_design_scene(tmp_path, capsys):
    rc = ballmill.main(["simulate", str(SCENES / "box.toml"), "--out", str(tmp_path / "run"), "--duration", "0.02",
                        "--set", "balls.count=500", "--no-progress"])
    assert rc == 0
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["n_balls"] == 500 and s["sim_time_s"] == 0.02
    assert "run folder" in capsys.readouterr().out
    # a user error is one line and exit status 2
    rc = ballmill.main(["simulate", str(SCENES / "box.toml"), "--out", str(tmp_path / "run2"), "--set", "balls.radius_mm=2"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "radius_mm" in err and "radius_m" in err and len(err.strip().splitlines()) == 1


def test_overrides_are_toml_values():
    assert parse_override("balls.count=5000") == (["balls", "count"], 5000)
    assert parse_override("box.periodic=[true, true, false]") == (["box", "periodic"], [True, True, False])
    assert parse_override("scene.type=drop") == (["scene", "type"], "drop")
    sc = load_scene(base(), ["contact.ball_ball.e_n=0.9", "balls.count=300"])
    assert sc.config["contact"]["ball_ball"]["e_n"] == 0.9 and sc.config["balls"]["count"] == 300
    assert sc.config["contact"]["ball_wall"]["e_n"] == 0.9  # ball_wall inherits ball_ball


@pytest.mark.parametrize(
    "override, words",
    [
        ({"balls.radius_mm": 2.5}, ["radius_mm", "did you mean radius_m"]),
        ({"balls.colour": "red"}, ["colour", "allowed"]),
        ({"contact.ball_wall.e_n": 1.2}, ["e_n = 1.2", "[contact.ball_wall]", "[0, 1]"]),
        ({"contact.ball_ball.e_t": -2}, ["e_t", "[-1, 1]"]),
        ({"balls.count": 200000}, ["packing fraction", "cannot be placed"]),
        ({"scene.type": "rotor"}, ["type", "box"]),
        ({"scene.duration_s": -1}, ["duration_s", "(0"]),
        ({"balls.count": 2.5}, ["count", "integer"]),
        ({"box.periodic": "yes"}, ["periodic", "true, false"]),
        ({"gravity.g_mps2": 9.81}, ["periodic along z"]),
        ({"contact.ball_ball.mu": 0.2}, ["mu and beta0"]),
        ({"contact.ball_pipe.e_n": 0.5}, ["ball_pipe", "ball_ball"]),
        ({"drum.radius_m": 0.1}, ["[drum]", "[box]"]),
        ({"box.size_m": [0.01, 0.05, 0.05]}, ["size_m[0]", "3 ball diameters"]),
    ],
)
def test_bad_values_name_key_value_and_what_is_allowed(override, words):
    with pytest.raises(ValueError) as exc:
        load_scene(base(), override)
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))


def test_missing_scene_file():
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        load_scene("nope.toml")


def test_a_curve_must_cover_the_speeds_or_say_how_it_extrapolates(tmp_path):
    c = make_curve("table", {}, quantity="e_n", table={"v_mps": [0.2, 1.0, 3.0], "value": [0.95, 0.9, 0.85]})
    d = c.to_dict()
    d.pop("extrapolation", None)
    (tmp_path / "silent.json").write_text(json.dumps(d))
    sc = base()
    sc["contact"]["ball_ball"]["e_n"] = {"curve": "silent.json"}
    # relative curve paths resolve against the scene file's folder
    with pytest.raises(ValueError, match="does not say how it extrapolates"):
        _load_in(tmp_path, sc)
    sc["contact"]["ball_ball"]["e_n"] = {"curve": "silent.json", "extrapolation": "clamp"}
    loaded = _load_in(tmp_path, sc)
    assert ("ball_ball", "e_n") in loaded.curves
    d["extrapolation"] = "model"
    d["params"] = {"fallback": {"model": "viscoelastic", "params": {"beta_v": 0.05}}}
    (tmp_path / "said.json").write_text(json.dumps(d))
    sc["contact"]["ball_ball"]["e_n"] = {"curve": "said.json"}
    assert _load_in(tmp_path, sc).curves[("ball_ball", "e_n")].extrapolation == "model"


def _load_in(folder, sc):
    lines = []
    for table, d in sc.items():
        if table == "contact":
            for pair, e in d.items():
                lines.append(f"[contact.{pair}]")
                for k, v in e.items():
                    lines.append(f"{k} = {_toml(v)}")
            continue
        lines.append(f"[{table}]")
        for k, v in d.items():
            lines.append(f"{k} = {_toml(v)}")
    p = folder / "scene.toml"
    p.write_text("\n".join(lines) + "\n")
    return load_scene(p)


def _toml(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from(["balls.count", "balls.radius_m", "balls.speed_mps", "contact.ball_ball.e_n",
                     "contact.ball_ball.e_t", "box.packing_fraction", "scene.duration_s", "collapse.tc_s"]),
    st.one_of(st.integers(-5, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
              st.booleans(), st.lists(st.integers(), max_size=3)),
)
def test_any_value_is_either_accepted_or_refused_clearly(key, value):
    sc = base()
    if key == "box.packing_fraction":
        sc["box"].pop("size_m")
    try:
        loaded = load_scene(sc, {key: value})
    except ValueError as exc:
        msg = str(exc)
        assert len(msg.splitlines()) == 1 and (" = " in msg or "[" in msg)
        return
    assert loaded.config["balls"]["count"] >= 1
