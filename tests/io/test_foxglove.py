"""The Foxglove channels of a recording, read back with protobuf's own decoder (mcap-protobuf-support
builds the message classes from the schema the file carries), not with anything of omnitwin's."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory

from tests.serving import running_server
from twin import assets
from twin.io.foxglove import GLTF_TO_FOXGLOVE, FoxgloveEncoder, encode
from twin.io.recorder import record_server
from twin.io.recording import open_recording
from twin.io.runs import write_run
from twin.model.params import RobotParams
from twin.service import ServerConfig
from twin.sim import TICK_ARRAYS, Run

pytestmark = pytest.mark.timeout(120)


def _decoded(path: Path, topics: list[str]) -> list[tuple[int, int, object]]:
    """(sequence, log time, decoded message) of every message on ``topics``, in file order."""
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [(message.sequence, message.log_time, decoded)
                for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics, log_time_order=False)]


def _yaw(rotation: object) -> float:
    """The angle about Z of a quaternion that turns about Z only (x = y = 0 checked)."""
    assert abs(rotation.x) < 1e-12 and abs(rotation.y) < 1e-12
    return 2.0 * math.atan2(rotation.z, rotation.w)


def _pitch(rotation: object) -> float:
    assert abs(rotation.x) < 1e-12 and abs(rotation.z) < 1e-12
    return 2.0 * math.atan2(rotation.y, rotation.w)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A served twin's recording: 1.5 s of table3 (75 steps, asked for once the recorder is on)."""
    path = tmp_path_factory.mktemp("fox") / "served.mcap"
    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True)) as server:
        recorder = record_server(server, path)
        assert server.submit("robot0", "step", {"n": 75}).result(60)["ok"]
    recorder.close()
    return path


def test_tf_decodes_to_the_twin_pose_at_every_tick(served: Path) -> None:
    rec = open_recording(served)
    states = {r.sequence: (r.log_time, r.data) for r in rec.states("robot0")}
    tfs = _decoded(served, ["/tf"])
    assert [seq for seq, _, _ in tfs] == sorted(states) and len(tfs) > 70  # one /tf per tick
    params = RobotParams()
    for seq, log_time, msg in tfs:
        assert states[seq][0] == log_time  # at the tick's own log time
        state = states[seq][1]
        x, y, phi, phi1, phi2 = state["q"]
        by_child = {t.child_frame_id: t for t in msg.transforms}
        assert len(by_child) == len(msg.transforms) == 9
        for t in msg.transforms:
            assert t.timestamp.seconds * 10**9 + t.timestamp.nanos == log_time
        odom = by_child["robot0/odom"]
        assert odom.parent_frame_id == "world" and (odom.translation.x, odom.rotation.w) == (0.0, 1.0)
        base = by_child["robot0/base_link"]
        assert base.parent_frame_id == "robot0/odom"
        assert (base.translation.x, base.translation.y, base.translation.z) == pytest.approx((x, y, 0.0), abs=1e-12)
        assert _wrap(_yaw(base.rotation) - phi) == pytest.approx(0.0, abs=1e-9)
        desired = by_child["robot0/desired"]
        assert (desired.translation.x, desired.translation.y) == pytest.approx(state["xd"][:2], abs=1e-12)
        assert _wrap(_yaw(desired.rotation) - state["xd"][2]) == pytest.approx(0.0, abs=1e-9)
        for c, phi_c, offset in ((1, phi1, params.L1), (2, phi2, -params.L2)):
            link = by_child[f"robot0/caster{c}_link"]
            assert link.parent_frame_id == "robot0/base_link"
            assert (link.translation.x, link.translation.y) == pytest.approx((offset, 0.0), abs=1e-12)
            assert _wrap(_yaw(link.rotation) - (phi_c - phi)) == pytest.approx(0.0, abs=1e-9)
            for side, centre, theta in zip(("right", "left"), assets.wheel_centres(params, c),
                                           state["theta"][2 * (c - 1):2 * c]):
                wheel = by_child[f"robot0/caster{c}_wheel_{side}_link"]
                assert wheel.parent_frame_id == f"robot0/caster{c}_link"
                assert [wheel.translation.x, wheel.translation.y, wheel.translation.z] == pytest.approx(centre)
                assert _wrap(_pitch(wheel.rotation) - theta) == pytest.approx(0.0, abs=1e-9)


def _mesh_bounds(glb: bytes) -> np.ndarray:
    """Bounds (2, 3) of a GLB's meshes as Foxglove places them: its glTF vertices turned by Foxglove's
    Y-up to Z-up rotation. The GLB is read by trimesh's glTF loader, which keeps glTF's axes."""
    scene = trimesh.load(trimesh.util.wrap_as_stream(glb), file_type="glb", force="scene")
    vertices = scene.to_mesh().vertices @ GLTF_TO_FOXGLOVE.T
    return np.array([vertices.min(axis=0), vertices.max(axis=0)])


def test_scene_holds_the_meshes_upright_on_their_frames(served: Path) -> None:
    scenes = _decoded(served, ["/scene"])
    first = scenes[0][2]
    models = {e.id: e for e in first.entities if e.models}
    assert set(models) == {f"robot0/{p}" for p in ("platform", "ghost", "caster1", "caster2", "caster1_wheel_right",
                                                    "caster1_wheel_left", "caster2_wheel_right",
                                                    "caster2_wheel_left")}
    built = assets.build(RobotParams())
    for name, mesh in [("platform", "platform"), ("caster1", "caster1"), ("caster2_wheel_right", "wheel2"),
                       ("ghost", "ghost")]:
        entity = models[f"robot0/{name}"]
        assert entity.frame_locked
        model = entity.models[0]
        assert model.media_type == "model/gltf-binary"
        assert _mesh_bounds(model.data) == pytest.approx(built[mesh].bounds, abs=1e-6)
    platform = _mesh_bounds(models["robot0/platform"].models[0].data)
    assert platform[1, 2] - platform[0, 2] == pytest.approx(assets.PLATFORM_SIZE[2], abs=1e-6)  # Z is up
    assert platform[1, 0] - platform[0, 0] == pytest.approx(assets.PLATFORM_SIZE[0], abs=1e-6)  # X is forward
    assert {e.frame_id for e in first.entities if e.models} >= {"robot0/base_link", "robot0/desired",
                                                                "robot0/caster1_wheel_left_link"}
    assert all(e.models for _, _, s in scenes for e in s.entities)  # /scene: the meshes only
    trails = [e for _, _, s in _decoded(served, ["/trails"]) for e in s.entities if e.lines]
    assert {e.id.rsplit("/", 1)[0] for e in trails} == {"robot0/trail/actual", "robot0/trail/desired"}
    assert all(e.frame_id == "world" and e.lifetime.seconds == 30 for e in trails)


def test_tracking_channel_names_the_numbers(served: Path) -> None:
    rec = open_recording(served)
    states = {r.sequence: r.data for r in rec.states("robot0")}
    rows = list(rec.records(keys=["/robot0/tracking"]))
    assert len(rows) == len(states)
    for row in rows:
        state = states[row.sequence]
        assert [row.data["e"][k] for k in ("x", "y", "phi")] == state["e"]
        assert [row.data["u"][k] for k in ("r1", "l1", "r2", "l2")] == state["u"]
        assert [row.data["caster"][k] for k in ("phi1", "phi2")] == state["q"][3:]
    assert rec.schemas["/robot0/tracking"]["title"] == "omnitwin.Tracking"


def test_a_headless_run_is_dated_from_its_epoch_and_carries_the_channels(tmp_path: Path) -> None:
    n = 11
    t = np.arange(n) * 0.02
    arrays = {name: np.zeros((n, spec.size)) for name, spec in TICK_ARRAYS.items()}
    arrays["q"][:, 0] = np.linspace(0.0, 0.1, n)
    run = Run("line", 0.02, t, **arrays)
    epoch = 1_780_000_000 * 10**9
    path = tmp_path / "run.mcap"
    write_run(run, path, epoch_ns=epoch)
    rec = open_recording(path)
    assert rec.metadata["clock"] == "sim" and rec.metadata["epoch_ns"] == str(epoch)
    assert [r.log_time for r in rec.states()] == [epoch + round(v * 1e9) for v in t]
    tfs = _decoded(path, ["/tf"])
    assert [log_time for _, log_time, _ in tfs] == [epoch + round(v * 1e9) for v in t]
    bases = [next(t for t in m.transforms if t.child_frame_id == "robot0/base_link") for _, _, m in tfs]
    assert [b.translation.x for b in bases] == pytest.approx(arrays["q"][:, 0])


def test_meshes_come_again_each_keyframe_and_when_asked() -> None:
    from twin.sim import Sample

    enc = FoxgloveEncoder(["a"], [RobotParams()], keyframe=1.0)
    sample = Sample(0, 0.0, **{name: np.zeros((1, spec.size)) for name, spec in TICK_ARRAYS.items()})

    def has_meshes(log_time: int) -> bool:
        for topic, msg in enc.tick(log_time, sample):
            if topic == "/scene":  # only when the meshes are due
                encoded = encode(msg)
                schema = Schema(id=1, name=encoded.schema_name, encoding=encoded.schema_encoding, data=encoded.schema)
                decoded = DecoderFactory().decoder_for("protobuf", schema)(encoded.data)
                return any(e.models for e in decoded.entities)
        return False

    assert [has_meshes(k * 500_000_000) for k in range(5)] == [True, False, True, False, True]
    enc.resend_meshes()
    assert has_meshes(2_100_000_000)


def test_the_committed_layout_is_the_generated_one_and_names_real_channels() -> None:
    import json

    from twin.io.foxglove_layout import layout

    committed = (Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json").read_text()
    assert committed == layout("robot0"), "regenerate: python -c 'from twin.io.foxglove_layout import layout; ...'"
    text = json.dumps(json.loads(committed))
    for name in ("/robot0/tracking.e.x", "/robot0/tracking.u.r1", "omnitwin/robot0/state", "robot0/base_link",
                 "ThreeDee", "/scene", "/trails"):
        assert name in text


def test_the_scene_renders_from_the_decoded_recording(served: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    out = tmp_path / "scene.png"
    script = Path(__file__).resolve().parents[2] / "scripts" / "foxglove_scene.py"
    subprocess.run([sys.executable, str(script), str(served), str(out)], check=True, timeout=60)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_diverged_robot_has_no_frames_and_no_trail_point() -> None:
    from twin.sim import Sample

    enc = FoxgloveEncoder(["a", "b"], [RobotParams()] * 2)
    arrays = {name: np.zeros((2, spec.size)) for name, spec in TICK_ARRAYS.items()}
    arrays["q"][1] = np.nan
    out = dict(enc.tick(0, Sample(0, 0.0, **arrays)))
    encoded = encode(out["/tf"])
    schema = Schema(id=1, name=encoded.schema_name, encoding=encoded.schema_encoding, data=encoded.schema)
    tf = DecoderFactory().decoder_for("protobuf", schema)(encoded.data)
    assert {t.child_frame_id.split("/")[0] for t in tf.transforms} == {"a"}
    assert out["/b/tracking"]["pose"] == {"x": None, "y": None, "phi": None}
