"""The scene's own computations: the arm it draws sits where the probe is, the board where the board job puts
it, poses come out of telemetry as sent, and the feed keeps only the newest messages."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from controller.dynamics import ArmModel
from controller.experiments.board import R_DESIRED, BoardConfig
from frontend.scene.arm import ArmPose, load_visuals
from frontend.scene.geometry import geometry_for
from frontend.scene.scene import R_PROBE_IMAGE, pose_from_telemetry
from frontend.scene.service import SceneFeed


def test_the_urdf_visuals_are_all_loaded() -> None:
    visuals = load_visuals()
    assert {v.link for v in visuals} == {
        "link_base",
        "link1",
        "link2",
        "link3",
        "link4",
        "link5",
        "link6",
        "ft_sensor",
        "probe",
    }
    probe = next(v for v in visuals if v.link == "probe")
    # The probe box (8 × 1.5 × 12 cm) ends at the tip frame, 12 cm along the probe link's z.
    assert np.allclose(probe.vertices.min(axis=0), [-0.04, -0.0075, 0.0], atol=1e-6)
    assert np.allclose(probe.vertices.max(axis=0), [0.04, 0.0075, 0.12], atol=1e-6)


def test_the_drawn_arm_puts_its_probe_tip_at_the_reported_pose() -> None:
    base = BoardConfig().base_xyz_m
    pose = ArmPose(base, ["probe"])
    T = np.eye(4)
    T[:3, :3] = R_DESIRED
    T[:3, 3] = (0.6, 0.05, 0.62)
    assert pose.solve(T)
    tip = ArmModel(base_xyz_m=base).tip_pose(pose.q_rad)
    np.testing.assert_allclose(tip, T, atol=1e-5)
    probe_link = pose.placements()["probe"]  # the tip is 12 cm along the probe link's z axis
    np.testing.assert_allclose(probe_link[:3, 3] + 0.12 * probe_link[:3, 2], T[:3, 3], atol=1e-5)


def test_the_board_is_drawn_where_the_board_job_builds_it() -> None:
    geometry = geometry_for("board", {})
    config = BoardConfig()
    assert geometry.base_xyz_m == config.base_xyz_m
    np.testing.assert_array_equal(geometry.R_world_probe_default, R_DESIRED)
    assert geometry.surface is not None
    v = geometry.surface.vertices
    assert v[:, 0].min() == pytest.approx(config.start_m[0])  # the face the probe presses on
    assert v[:, 2].min() < config.start_m[2] < v[:, 2].max()


def test_an_unknown_job_gets_a_bare_arm() -> None:
    geometry = geometry_for("hold", {})
    assert geometry.surface is None and geometry.R_world_probe_default is None


def test_poses_come_from_telemetry_or_the_jobs_orientation() -> None:
    full = {"p_world_probe_m": [0.5, 0.0, 0.3], "q_world_probe_wxyz": [0.0, 1.0, 0.0, 0.0]}
    T = pose_from_telemetry(full, None)
    assert T is not None
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)  # 180° about x
    position_only = {"p_world_probe_m": [0.6, 0.0, 0.6], "q_world_probe_wxyz": None}
    assert pose_from_telemetry(position_only, None) is None  # nothing is guessed
    T = pose_from_telemetry(position_only, R_DESIRED)
    assert T is not None and np.array_equal(T[:3, :3], R_DESIRED)
    assert pose_from_telemetry({"p_world_probe_m": None}, R_DESIRED) is None


def test_the_image_plane_holds_the_probe_face_and_depth() -> None:
    # Image columns along the probe's x (its face), image rows going down = deeper = +z of the probe.
    np.testing.assert_array_equal(R_PROBE_IMAGE[:, 0], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(-R_PROBE_IMAGE[:, 1], [0.0, 0.0, 1.0])
    assert np.linalg.det(R_PROBE_IMAGE) == pytest.approx(1.0)


def test_the_feed_keeps_only_the_newest_of_each_kind() -> None:
    lines = [
        {"type": "scan", "scan_id": 3, "job": "board", "params": {}},
        *({"type": "telemetry", "seq": k} for k in range(5)),
        {"type": "frame", "time_s": 0.1},
        {"type": "frame", "time_s": 0.2},
    ]
    stream = io.BytesIO(b"".join(json.dumps(m).encode() + b"\n" for m in lines) + b"not json\n")
    feed = SceneFeed(stream)
    assert feed.closed.wait(5.0)  # end of input: the backend is gone
    latest = feed.take()
    assert latest["scan"] is not None and latest["scan"]["scan_id"] == 3
    assert latest["telemetry"] == {"type": "telemetry", "seq": 4}
    assert latest["frame"] == {"type": "frame", "time_s": 0.2}
    assert feed.take() == {"scan": None, "telemetry": None, "frame": None}


def test_in_teach_mode_the_arm_follows_the_handle_and_recordings_are_handed_over() -> None:
    import socket

    import viser

    from frontend.scene.teach import TeachDriver, TeachPanel

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    drawn: list[np.ndarray] = []
    handed: list[dict[str, object]] = []
    panel = TeachPanel(server)
    driver = TeachDriver(server, panel, lambda q, T: drawn.append(T), 7, "parametric-back", handed.append)
    assert panel.visible and panel.driver is driver
    try:
        start = driver.step().p_world_probe_m.copy()
        for _ in range(300):  # settle on the skin, pressing
            driver.step()
        target = driver._handle.position + np.array([0.0, 0.03, 0.0])  # drag 3 cm along the spine
        driver._handle.position = target
        driver._moved(None)
        driver.start_recording()
        for _ in range(1500):  # 1.5 s of teach mode at 1 kHz
            obs = driver.step()
        driver.stop_and_save()
        moved = obs.p_world_probe_m - start
        assert moved[1] == pytest.approx(0.03, abs=0.005), moved  # the arm followed the hand along y
        assert abs(moved[0]) < 0.005  # and did not wander sideways
        assert obs.pressing_force_n > 1.0  # still pressing on the back
        assert len(handed) == 1 and handed[0]["session_id"] == 7
        document = handed[0]["document"]
        assert isinstance(document, dict) and document["schema"] == "sonospine.demo/1"
        samples = document["samples"]["time_s"]
        assert 28 <= len(samples) <= 32  # 1.5 s at 20 Hz
    finally:
        driver.close()
        server.stop()
    assert not panel.visible and panel.driver is None  # hidden again for the next session


def test_only_connections_the_relay_opened_as_a_teachers_get_the_teach_controls() -> None:
    """The backend's relay opens technicians' and admins' scene connections on /teach, everyone else's on /view;
    the scene gives the Record controls to the former only (a clinician watching a scan never sees them)."""
    import socket
    import time

    import msgspec
    import viser
    from viser import _messages
    from websockets.sync.client import connect

    from frontend.scene.teach import TeachPanel

    # viser counts a browser as a client from its first camera message.
    camera = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(0.0, 0.0, 1.0),
        fov=1.0,
        near=0.01,
        far=10.0,
        image_height=480,
        image_width=640,
        look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0),
    )
    hello = msgspec.msgpack.encode(camera.as_serializable_dict())

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    panel = TeachPanel(server)
    protocol = f"viser-v{viser.__version__}"
    try:
        with (
            connect(f"ws://127.0.0.1:{port}/view", subprotocols=[protocol]) as viewer,  # type: ignore[list-item]
            connect(f"ws://127.0.0.1:{port}/teach", subprotocols=[protocol]) as teacher,  # type: ignore[list-item]
        ):
            viewer.send(hello)
            teacher.send(hello)
            deadline = time.monotonic() + 10.0
            while (len(server.get_clients()) < 2 or not panel.teacher_clients) and time.monotonic() < deadline:
                time.sleep(0.05)  # (connect callbacks run just after a client is registered)
            time.sleep(0.5)
            assert len(server.get_clients()) == 2, "both connections should be viser clients"
            assert len(panel.teacher_clients) == 1  # the /teach one only
            assert viewer.protocol.state.name == "OPEN" and teacher.protocol.state.name == "OPEN"
    finally:
        server.stop()
