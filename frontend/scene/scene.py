"""The console's 3D scene in viser: set up once, then only handles are updated.

Contents: floor grid, the arm (URDF visuals placed by IK from the probe pose), the touched surface (board or
the phantom's skin), the probe's trace, and the newest ultrasound frame drawn in the probe's imaging plane.
"""

from __future__ import annotations

import base64
import io
import threading
import time
from typing import Any

import numpy as np
import numpy.typing as npt
import viser
from PIL import Image
from scipy.spatial.transform import Rotation

from frontend.scene.arm import ArmPose, load_visuals
from frontend.scene.geometry import JobGeometry

FloatArray = npt.NDArray[np.float64]
TRACE_STEP_M = 1e-3  # a new trace point every millimetre of probe travel
TRACE_MAX_POINTS = 4000
TRACE_REDRAW_S = 0.25  # the trace is redrawn at most 4 times a second
TRACE_COLOR = np.array([11, 79, 138], dtype=np.uint8)
PROBE_COLOR = (235, 110, 20)  # the probe stands out from the grey arm and the skin
SIDE_VIEW = np.array([0.0, -1.0, 0.35])  # from the side (−y), a little above
VIEW_MARGIN = 1.1  # camera distance, in sizes of the framed box
# The image plane in the probe frame E: image columns along x_E, image rows (depth) along +z_E (into the body).
R_PROBE_IMAGE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _wxyz(R: FloatArray) -> FloatArray:
    return np.asarray(Rotation.from_matrix(R).as_quat(scalar_first=True))


def pose_from_telemetry(message: dict[str, Any], R_default: FloatArray | None) -> FloatArray | None:
    """T_world_probe (4, 4) from a telemetry sample; None when it has no position, or no orientation to assume."""
    p = message.get("p_world_probe_m")
    q = message.get("q_world_probe_wxyz")
    if p is None or any(v is None for v in p):
        return None
    T = np.eye(4)
    T[:3, 3] = p
    if q is not None and all(v is not None for v in q):
        T[:3, :3] = Rotation.from_quat(q, scalar_first=True).as_matrix()
    elif R_default is not None:
        T[:3, :3] = R_default
    else:
        return None
    return T


class ConsoleScene:
    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self._lock = threading.Lock()
        visuals = load_visuals()
        self._links = sorted({v.link for v in visuals})
        server.gui.configure_theme(
            control_layout="collapsible", control_width="small", show_logo=False, show_share_button=False
        )
        server.scene.set_up_direction("+z")
        # No environment map and no shadows: the scene must stay cheap where WebGL runs in software.
        server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        server.initial_camera.position = (0.45, -1.05, 0.95)  # from the side: arm, probe and surface all in view
        server.initial_camera.look_at = (0.35, 0.0, 0.5)
        server.scene.add_grid("/floor", width=2.0, height=2.0, cell_size=0.1, position=(0.5, 0.0, 0.0))
        self._meshes = {
            v.name: (
                v.link,
                server.scene.add_mesh_simple(
                    f"/arm/{v.name}",
                    v.vertices,
                    v.faces,
                    color=PROBE_COLOR if v.link == "probe" else v.color,
                    cast_shadow=False,
                    receive_shadow=False,
                ),
            )
            for v in visuals
        }
        self._surface: Any = None
        self._trace: Any = None
        self._trace_points: list[FloatArray] = []
        self._trace_drawn_at = 0.0
        self._image: Any = None
        self._label = server.gui.add_markdown("No scan running.")
        self.geometry = JobGeometry((0.0, 0.0, 0.0), None, None)
        self._arm = ArmPose(self.geometry.base_xyz_m, self._links)
        self._draw_arm()

    def show_job(self, scan_id: int, job: str, geometry: JobGeometry) -> None:
        """A new scan: its base, its surface, an empty trace."""
        with self._lock:
            self.geometry = geometry
            self._arm = ArmPose(geometry.base_xyz_m, self._links)
            if self._surface is not None:
                self._surface.remove()
                self._surface = None
            if geometry.surface is not None:
                s = geometry.surface
                self._surface = self.server.scene.add_mesh_simple(
                    f"/surface/{s.name}",
                    s.vertices,
                    s.faces,
                    color=s.color,
                    side="double",
                    cast_shadow=False,
                    receive_shadow=False,
                )
            self._trace_points = []
            if self._trace is not None:
                self._trace.remove()
                self._trace = None
            if self._image is not None:
                self._image.visible = False
            self._label.content = f"**Scan {scan_id}** · job `{job}`"
            self._draw_arm()
            self._frame_job(geometry)

    def frame_view(self, points_m: FloatArray, towards_m: FloatArray | None = None) -> None:
        """Point every camera (and that of browsers still to connect) at ``points_m`` (N, 3) so that they fill the
        view — the back and the probe, not the whole room — looking from the side and from ``towards_m`` (the
        probe's side of the surface: never from behind the board or under the table)."""
        lo, hi = points_m.min(axis=0), points_m.max(axis=0)
        centre = (lo + hi) / 2.0
        size = float(max(np.linalg.norm(hi - lo), 0.25))
        direction = SIDE_VIEW / np.linalg.norm(SIDE_VIEW)
        if towards_m is not None and np.linalg.norm(towards_m - centre) > 1e-6:
            direction = 0.8 * direction + 0.6 * (towards_m - centre) / np.linalg.norm(towards_m - centre)
            direction /= np.linalg.norm(direction)
        position = centre + VIEW_MARGIN * size * direction
        self.server.initial_camera.position = tuple(position)
        self.server.initial_camera.look_at = tuple(centre)
        for client in self.server.get_clients().values():
            client.camera.position = tuple(position)
            client.camera.look_at = tuple(centre)

    def _frame_job(self, geometry: JobGeometry) -> None:
        """What a scan's view frames: the surface it touches, from the side the probe is on."""
        if geometry.surface is None:
            return
        probe = self._arm.placements()["probe"][:3, 3] if "probe" in self._links else None
        self.frame_view(np.asarray(geometry.surface.vertices, dtype=np.float64), probe)

    def show_teach(self, session_id: int, geometry: JobGeometry) -> None:
        """A teach session: the arm is drawn from the teach simulation's joint angles (``draw_arm_q``)."""
        self.show_job(session_id, "teach", geometry)
        with self._lock:
            self._label.content = f"**Teach session {session_id}** · drag the handle at the probe"

    def frame_teach(self, geometry: JobGeometry, T_world_probe: FloatArray) -> None:
        """The teach view: close on the probe and the part of the back around it, where the handle is."""
        if geometry.surface is None:
            return
        surface = np.asarray(geometry.surface.vertices, dtype=np.float64)
        near = surface[np.linalg.norm(surface - T_world_probe[:3, 3], axis=1) < 0.25]
        points = np.vstack([near if len(near) else surface, T_world_probe[:3, 3]])
        self.frame_view(points, T_world_probe[:3, 3] + np.array([0.0, 0.0, 0.3]))

    def draw_arm_q(self, q_rad: FloatArray, T_world_probe: FloatArray) -> None:
        with self._lock:
            self._arm.q_rad = np.asarray(q_rad, dtype=float).copy()
            self._draw_arm()
            self._extend_trace(T_world_probe[:3, 3])

    def _draw_arm(self) -> None:
        placements = self._arm.placements()
        with self.server.atomic():
            for link, handle in self._meshes.values():
                T = placements[link]
                handle.position = T[:3, 3]
                handle.wxyz = _wxyz(T[:3, :3])

    def update_pose(self, T_world_probe: FloatArray, state: str, force_n: float | None) -> None:
        with self._lock:
            self._arm.solve(T_world_probe)
            self._draw_arm()
            self._extend_trace(T_world_probe[:3, 3])
            force = "—" if force_n is None else f"{force_n:.2f} N"
            self._label.content = f"{self._label.content.split(' · state')[0]} · state `{state}` · force {force}"

    def _extend_trace(self, p: FloatArray) -> None:
        """Add the probe tip to the trace once it has moved TRACE_STEP_M (caller holds the lock)."""
        if not self._trace_points or np.linalg.norm(p - self._trace_points[-1]) >= TRACE_STEP_M:
            self._trace_points.append(p.copy())
            del self._trace_points[:-TRACE_MAX_POINTS]
            self._draw_trace()

    def _draw_trace(self) -> None:
        now = time.monotonic()
        if len(self._trace_points) < 2 or now - self._trace_drawn_at < TRACE_REDRAW_S:
            return
        self._trace_drawn_at = now
        points = np.asarray(self._trace_points, dtype=np.float32)
        segments = np.stack([points[:-1], points[1:]], axis=1)
        colors = np.broadcast_to(TRACE_COLOR, segments.shape).copy()
        if self._trace is None:
            self._trace = self.server.scene.add_line_segments(
                "/trace", segments, colors=colors, thickness=3.0, thickness_units="screen"
            )
        else:
            with self.server.atomic():
                self._trace.points = segments
                self._trace.colors = colors

    def update_frame(self, message: dict[str, Any]) -> None:
        """The newest ultrasound frame, drawn where it was taken (in the probe's imaging plane)."""
        image = np.asarray(Image.open(io.BytesIO(base64.b64decode(message["data_b64"]))).convert("RGB"))
        detection = message.get("detection") or {}
        pixel_mm = detection.get("pixel_mm") or 0.2  # stored-image pixel size; the scan job reports it
        scale = message.get("scale") or 1.0
        width_m = image.shape[1] / scale * pixel_mm / 1e3
        height_m = image.shape[0] / scale * pixel_mm / 1e3
        T = np.asarray(message["T_world_probe"], dtype=float)
        R = T[:3, :3] @ R_PROBE_IMAGE
        position = T[:3, 3] + T[:3, :3] @ np.array([0.0, 0.0, height_m / 2.0])
        with self._lock:
            if self._image is None:
                self._image = self.server.scene.add_image(
                    "/frame",
                    image,
                    width_m,
                    height_m,
                    format="jpeg",
                    position=position,
                    wxyz=_wxyz(R),
                    cast_shadow=False,
                    receive_shadow=False,
                )
            else:
                self._image.image = image
                self._image.render_width, self._image.render_height = width_m, height_m
                self._image.position, self._image.wxyz = position, _wxyz(R)
                self._image.visible = True
