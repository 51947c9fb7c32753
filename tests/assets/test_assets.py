"""The mesh builder: sizes from Section 5.1, frames where docs/model.md section 1 puts them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from twin import assets
from twin.cli import main
from twin.model.params import RobotParams

REPO = Path(__file__).resolve().parents[2]


def part_centres(scene) -> dict[str, np.ndarray]:
    """Centre of each named sub-mesh's bounding box, in the part's frame."""
    out = {}
    for node in scene.graph.nodes_geometry:
        transform, geom = scene.graph[node]
        bounds = scene.geometry[geom].bounds
        out[node] = bounds.mean(axis=0) + transform[:3, 3]
    return out


def part_bounds(scene, name: str) -> np.ndarray:
    transform, geom = scene.graph[name]
    return scene.geometry[geom].bounds + transform[:3, 3]


def test_platform_has_section_5_1_size_and_sits_between_the_steering_axes(params):
    scene = assets.platform(params)
    lo, hi = scene.bounds
    np.testing.assert_allclose(hi - lo, assets.PLATFORM_SIZE, atol=1e-12)
    assert hi[0] - lo[0] == pytest.approx(1.1) and hi[1] - lo[1] == pytest.approx(0.6)
    # Centred between +L1 and -L2 on X, symmetric on Y, resting on the casters.
    assert (lo[0] + hi[0]) / 2 == pytest.approx((params.L1 - params.L2) / 2)
    assert lo[1] == pytest.approx(-hi[1])
    assert lo[2] == pytest.approx(assets.platform_underside(params))
    # Both steering axes lie under the platform's footprint.
    for i in (1, 2):
        x, y = assets.steering_axis(params, i)
        assert lo[0] < x < hi[0] and y == 0.0
    assert assets.steering_axis(params, 1)[0] == params.L1
    assert assets.steering_axis(params, 2)[0] == -params.L2


@pytest.mark.parametrize("i", [1, 2])
def test_caster_frame_axle_behind_the_axis_wheels_at_plus_minus_d(i):
    p = RobotParams(**{f"s{i}": 0.1, f"d{i}": 0.2, f"r{i}": 0.08})
    d, r, s = 0.2, 0.08, 0.1
    scene = assets.caster(p, i)
    centres = part_centres(scene)
    np.testing.assert_allclose(centres["axle"], [-s, 0.0, r], atol=1e-12)
    axle = part_bounds(scene, "axle")
    np.testing.assert_allclose(axle[:, 1], [-d, d], atol=1e-12)  # the axle spans the two wheels
    # The steering shaft rises along the steering axis (x = y = 0) up to the platform.
    shaft = part_bounds(scene, "steering_shaft")
    np.testing.assert_allclose(shaft[:, :2].mean(axis=0), [0.0, 0.0], atol=1e-12)
    assert shaft[1, 2] <= assets.platform_underside(p) + 1e-12
    assert part_bounds(scene, "bearing")[1, 2] == pytest.approx(assets.platform_underside(p))
    # The passive auxiliary caster sits in front of the axis (+Xi) and touches the ground.
    aux = part_bounds(scene, "aux_wheel")
    assert aux[0, 0] > 0.0 and aux[0, 2] == pytest.approx(0.0, abs=1e-12)
    assert aux[1, 2] == pytest.approx(2 * assets.AUX_WHEEL_RADIUS)
    # Right motor on -Yi, left on +Yi.
    assert centres["motor_right"][1] < 0 < centres["motor_left"][1]
    # The wheel centres: right at -d Yi, left at +d Yi from the axle midpoint.
    np.testing.assert_allclose(assets.wheel_centres(p, i), [[-s, -d, r], [-s, d, r]])


@pytest.mark.parametrize("i", [1, 2])
def test_wheel_is_centred_with_radius_r_and_spins_about_y(i):
    p = RobotParams(**{f"r{i}": 0.07})
    lo, hi = assets.wheel(p, i).bounds
    np.testing.assert_allclose(lo + hi, 0.0, atol=1e-12)
    assert hi[0] == pytest.approx(0.07) and hi[2] == pytest.approx(0.07)  # round in X-Z
    assert hi[1] < 0.07 / 2  # thin along its spin axis Y
    tire = part_bounds(assets.wheel(p, i), "tire")
    assert tire[1, 1] - tire[0, 1] == pytest.approx(assets.WHEEL_WIDTH)


def test_bad_caster_index_is_a_clear_error(params):
    for func in (assets.caster, assets.wheel, assets.wheel_centres, assets.steering_axis):
        with pytest.raises(ValueError, match="1 or 2"):
            func(params, 3)


def test_glb_round_trip_keeps_named_parts_and_geometry(params):
    for name, scene in assets.build(params).items():
        back = assets.load_glb(assets.glb(scene))
        assert set(back.graph.nodes_geometry) == set(scene.graph.nodes_geometry), name
        np.testing.assert_allclose(back.bounds, scene.bounds, atol=1e-6)


def test_committed_assets_match_the_builder(params):
    built = assets.build(params)
    for name in assets.PARTS:
        path = REPO / "assets" / f"{name}.glb"
        assert path.exists(), f"{path} is missing: run `omnitwin assets`"
        assert path.stat().st_size < 64 * 1024, f"{path} is not small"
        stored = assets.load_glb(path.read_bytes())
        want = part_centres(built[name])
        got = part_centres(stored)
        assert set(got) == set(want), name
        for part, centre in want.items():
            np.testing.assert_allclose(got[part], centre, atol=1e-6, err_msg=f"{name}/{part}")


def test_cli_writes_every_part_from_a_parameter_file(tmp_path, capsys):
    RobotParams(r1=0.08).to_toml(tmp_path / "robot.toml")
    out = tmp_path / "meshes"
    assert main(["assets", "--out", str(out), "--params", str(tmp_path / "robot.toml")]) == 0
    printed = capsys.readouterr().out
    for name in assets.PARTS:
        assert (out / f"{name}.glb").exists() and f"{name}.glb" in printed
    wheel = assets.load_glb((out / "wheel1.glb").read_bytes())
    assert wheel.bounds[1, 0] == pytest.approx(0.08, abs=1e-6)


def test_cli_missing_parameter_file_is_a_clear_error(tmp_path, capsys):
    assert main(["assets", "--out", str(tmp_path / "x"), "--params", str(tmp_path / "nope.toml")]) == 2
    assert "--params: no such file" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
