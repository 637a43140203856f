"""Bird's-eye rendering with OpenCV: roads, buildings, vehicles, camera FOV, LiDAR hits, V2V link, mode.

Pure drawing: :func:`draw_frame` returns a BGR ``uint8`` image (H, W, 3) for one frame; :func:`write_frames`
writes a sequence to ``.mp4`` (``cv2.VideoWriter``, mp4v), ``.gif`` (Pillow) or ``.png`` (one frame, or a
contact sheet of several), each through :func:`core.writing.atomic_path` (a temporary file, renamed
when done). The view is a fixed world window (:class:`View`) so frames line up in a video.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from sightline.core.tables import Mode
from sightline.core.writing import atomic_path
from sightline.sensors.camera import fov_polygon
from sightline.sensors.config import CameraConfig, LidarConfig
from sightline.sensors.errors import RenderError
from sightline.sensors.geometry import FloatArray, Footprints
from sightline.sensors.registry import Registry
from sightline.sensors.snapshot import Snapshot

Image = NDArray[np.uint8]

MODE_COLOURS: dict[str, tuple[int, int, int]] = {
    Mode.EGO: (60, 180, 60),
    Mode.COOP: (0, 165, 255),
    Mode.NONE: (80, 80, 200),
}
"""BGR colour of each fusion mode's label and link line."""
VEHICLE_COLOURS: tuple[tuple[int, int, int], ...] = (
    (200, 120, 40),
    (40, 40, 220),
    (160, 60, 160),
    (40, 160, 160),
)
"""BGR colour of the snapshot's vehicles, in its order (a replayed run's snapshot puts the ego first)."""
STATIC_COLOUR = (95, 95, 95)
"""BGR colour of parked and waiting vehicles (a snapshot's vehicles past its ``n_tracked``), unlabelled."""
BACKGROUND_COLOUR = (235, 235, 235)
ROAD_COLOUR = (150, 150, 150)
BUILDING_COLOUR = (120, 110, 100)
FOV_COLOUR = (120, 220, 250)
FOV_ALPHA = 0.35
"""The camera wedges' colour, blended over the scene at this weight."""
LIDAR_COLOUR = (30, 30, 230)
"""LiDAR hits; the range ring is drawn in :data:`LIDAR_RANGE_COLOUR`."""
LIDAR_RANGE_COLOUR = (150, 150, 230)
V2V_EQUIPPED_COLOUR = (130, 130, 130)
"""The dashed link to an equipped target whose message did not arrive this frame."""


def rgb(bgr: tuple[int, int, int]) -> tuple[float, float, float]:
    """A BGR ``uint8`` colour of this module as matplotlib's RGB floats in [0, 1] (for legends)."""
    return (bgr[2] / 255.0, bgr[1] / 255.0, bgr[0] / 255.0)


@dataclass(frozen=True)
class View:
    """World window mapped onto the image: ``x0_m, y0_m`` bottom-left corner, ``px_per_m`` scale."""

    x0_m: float
    y0_m: float
    px_per_m: float
    width_px: int
    height_px: int

    @staticmethod
    def fit(
        points: FloatArray, width_px: int = 800, margin_m: float = 1.0, max_aspect: float | None = None
    ) -> View:
        """A view covering all ``points`` (K, 2) with a margin, ``width_px`` wide, aspect kept; with
        ``max_aspect`` the shorter side is widened about the centre until neither side is more than
        that many times the other (a straight track then still shows its surroundings)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        lo, hi = p.min(axis=0) - margin_m, p.max(axis=0) + margin_m
        span = np.maximum(hi - lo, 1e-3)
        if max_aspect is not None:
            grown = np.maximum(span, span[::-1] / max_aspect)
            lo, span = lo - (grown - span) / 2.0, grown
        scale = width_px / span[0]
        height = max(math.ceil(span[1] * scale), 64)
        return View(float(lo[0]), float(lo[1]), float(scale), int(width_px), int(height))

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """The window in world metres, ``(x_left, x_right, y_bottom, y_top)`` (matplotlib's
        ``imshow(extent=...)`` for an image drawn in this view, ``origin="upper"``)."""
        return (
            self.x0_m,
            self.x0_m + self.width_px / self.px_per_m,
            self.y0_m,
            self.y0_m + self.height_px / self.px_per_m,
        )

    def to_px(self, pts: FloatArray) -> NDArray[np.int32]:
        """World (K, 2) -> integer pixel (K, 2), +y up on screen."""
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        u = (p[:, 0] - self.x0_m) * self.px_per_m
        v = self.height_px - (p[:, 1] - self.y0_m) * self.px_per_m
        return np.round(np.column_stack([u, v])).astype(np.int32)


@dataclass(frozen=True)
class LinkState:
    """V2V link to draw for one (ego, target): ``received`` a fresh message, ``equipped`` target."""

    ego_id: str
    target_id: str
    equipped: bool
    received: bool


@dataclass(frozen=True, eq=False)
class Overlay:
    """What :func:`draw_frame` draws over the roads, buildings and vehicles (all optional).

    Attributes:
        cameras, ego_id: draw this vehicle's cameras' FOV wedges (both needed).
        lidar_points: (M, 2) world LiDAR hits of the ego, metres.
        links: V2V links (line from target to ego: solid = fresh message, dashed-grey = equipped only).
        mode: the ego's fusion mode for the target (label colour per :data:`MODE_COLOURS`).
        title: the label's text, top left (followed by the mode).
        lidar: the ego's LiDAR: draw its ``max_range_m`` ring around its mount (needs ``ego_id``).
    """

    cameras: Sequence[CameraConfig] = ()
    ego_id: str | None = None
    lidar_points: FloatArray | None = None
    links: Sequence[LinkState] = ()
    mode: str | None = None
    title: str = ""
    lidar: LidarConfig | None = None


def draw_frame(
    view: View,
    lanes: Sequence[tuple[FloatArray, float]],
    footprints: Footprints,
    snap: Snapshot,
    overlay: Overlay = Overlay(),
) -> Image:
    """One bird's-eye frame, drawn back to front: roads, buildings, the ego's camera wedges (blended),
    the ego's LiDAR range ring, vehicles, LiDAR hits, V2V links, the label.

    Args:
        lanes: (polyline (K, 2) world metres, lane width m) per lane.
        overlay: what to draw over the scene (:class:`Overlay`).
    """
    img = np.full((view.height_px, view.width_px, 3), BACKGROUND_COLOUR, dtype=np.uint8)
    _draw_lanes(img, view, lanes)
    for poly in footprints.polygons:
        cv2.fillPoly(img, [view.to_px(poly)], BUILDING_COLOUR, cv2.LINE_AA)
    ego_here = overlay.ego_id is not None and overlay.ego_id in snap.ids
    if overlay.cameras and ego_here:
        img = _blend_fovs(img, view, snap, overlay.cameras, str(overlay.ego_id))
    if overlay.lidar is not None and ego_here:
        _draw_lidar_range(img, view, snap, overlay.lidar, str(overlay.ego_id))
    _draw_vehicles(img, view, snap)
    if overlay.lidar_points is not None and len(overlay.lidar_points):
        for p in view.to_px(overlay.lidar_points):
            cv2.circle(img, (int(p[0]), int(p[1])), 1, LIDAR_COLOUR, -1)
    _draw_links(img, view, snap, overlay.links)
    mode = overlay.mode
    text = overlay.title + (f"  mode: {mode}" if mode else "")
    if text:
        cv2.putText(
            img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, MODE_COLOURS.get(mode or "", (0, 0, 0)), 2
        )
    return img


def _draw_lanes(img: Image, view: View, lanes: Sequence[tuple[FloatArray, float]]) -> None:
    """Each lane as a grey band of its width (at least 1 px) with a white centre line, in place."""
    for line, width in lanes:
        pts = view.to_px(line)
        if len(pts) >= 2:
            thick = max(round(width * view.px_per_m), 1)
            cv2.polylines(img, [pts], False, ROAD_COLOUR, thick, cv2.LINE_AA)
            cv2.polylines(img, [pts], False, (255, 255, 255), 1, cv2.LINE_AA)


def _blend_fovs(
    img: Image, view: View, snap: Snapshot, cameras: Sequence[CameraConfig], ego_id: str
) -> Image:
    """A new image: ``img`` with the FOV wedge of each of ``ego_id``'s cameras blended in at
    :data:`FOV_ALPHA`."""
    k = snap.index(ego_id)
    pose = (float(snap.x_m[k]), float(snap.y_m[k]), float(snap.heading_rad[k]))
    wedges = img.copy()
    for camera in cameras:
        cv2.fillPoly(wedges, [view.to_px(fov_polygon(camera, pose))], FOV_COLOUR, cv2.LINE_AA)
    return np.asarray(cv2.addWeighted(wedges, FOV_ALPHA, img, 1.0 - FOV_ALPHA, 0.0), dtype=np.uint8)


def lidar_centre(lidar: LidarConfig, pose: tuple[float, float, float]) -> tuple[float, float]:
    """World position (m) of the LiDAR mounted ``forward_m`` ahead and ``lateral_m`` left of ``pose``."""
    x, y, h = pose
    c, s = math.cos(h), math.sin(h)
    return (x + lidar.forward_m * c - lidar.lateral_m * s, y + lidar.forward_m * s + lidar.lateral_m * c)


def _draw_lidar_range(img: Image, view: View, snap: Snapshot, lidar: LidarConfig, ego_id: str) -> None:
    """The ring at the LiDAR's ``max_range_m`` around its mount on ``ego_id``, in place."""
    k = snap.index(ego_id)
    centre = lidar_centre(lidar, (float(snap.x_m[k]), float(snap.y_m[k]), float(snap.heading_rad[k])))
    c = view.to_px(np.array([centre]))[0]
    radius = max(round(lidar.max_range_m * view.px_per_m), 1)
    cv2.circle(img, (int(c[0]), int(c[1])), radius, LIDAR_RANGE_COLOUR, 1, cv2.LINE_AA)


def _draw_vehicles(img: Image, view: View, snap: Snapshot) -> None:
    """Each vehicle's footprint in its colour, its id beside its centre (parked and waiting vehicles in
    :data:`STATIC_COLOUR`, no id), in place."""
    corners = snap.corners()
    for n in range(snap.n_tracked, len(snap.ids)):
        cv2.fillPoly(img, [view.to_px(corners[n])], STATIC_COLOUR, cv2.LINE_AA)
    for n, vid in enumerate(snap.ids[: snap.n_tracked]):
        colour = VEHICLE_COLOURS[n % len(VEHICLE_COLOURS)]
        cv2.fillPoly(img, [view.to_px(corners[n])], colour, cv2.LINE_AA)
        tip = view.to_px(np.array([[snap.x_m[n], snap.y_m[n]]]))[0]
        cv2.putText(img, vid, (int(tip[0]) + 6, int(tip[1]) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1)


def _draw_links(img: Image, view: View, snap: Snapshot, links: Sequence[LinkState]) -> None:
    """Each V2V link between two present vehicles, target to ego, in place: solid in the coop colour
    for a fresh message, dashed grey for an equipped target without one."""
    for link in links:
        if link.ego_id not in snap.ids or link.target_id not in snap.ids:
            continue
        a = view.to_px(
            np.array([[snap.x_m[snap.index(link.target_id)], snap.y_m[snap.index(link.target_id)]]])
        )[0]
        b = view.to_px(np.array([[snap.x_m[snap.index(link.ego_id)], snap.y_m[snap.index(link.ego_id)]]]))[0]
        if link.received:
            cv2.line(img, tuple(map(int, a)), tuple(map(int, b)), MODE_COLOURS[Mode.COOP], 2, cv2.LINE_AA)
        elif link.equipped:
            _dashed(img, a, b, V2V_EQUIPPED_COLOUR)


def _dashed(img: Image, a: NDArray[np.int32], b: NDArray[np.int32], colour: tuple[int, int, int]) -> None:
    n = max(int(np.hypot(*(b - a)) // 8), 1)
    for k in range(0, n, 2):
        p = a + (b - a) * k / n
        q = a + (b - a) * min(k + 1, n) / n
        cv2.line(img, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), colour, 1, cv2.LINE_AA)


def contact_sheet(frames: Sequence[Image], columns: int = 4) -> Image:
    """Tile frames (same shape) row-major into one image, padding with white."""
    if not frames:
        raise RenderError("no frames to tile")
    h, w = frames[0].shape[:2]
    rows = math.ceil(len(frames) / columns)
    sheet = np.full((rows * h, min(columns, len(frames)) * w, 3), 255, dtype=np.uint8)
    for n, f in enumerate(frames):
        r, c = divmod(n, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = f
    return sheet


def _write_mp4(path: Path, frames: Sequence[Image], fps: float) -> None:
    h, w = frames[0].shape[:2]
    with atomic_path(path) as tmp:
        out = cv2.VideoWriter(str(tmp), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
        if not out.isOpened():
            raise RenderError(f"{path}: OpenCV could not open an mp4v writer")
        try:
            for f in frames:
                out.write(np.ascontiguousarray(f))
        finally:
            out.release()


def _write_gif(path: Path, frames: Sequence[Image], fps: float) -> None:
    from PIL import Image as PilImage

    imgs = [PilImage.fromarray(cv2.cvtColor(f, cv2.COLOR_BGR2RGB)) for f in frames]
    with atomic_path(path) as tmp:
        imgs[0].save(tmp, save_all=True, append_images=imgs[1:], duration=round(1000.0 / fps), loop=0)


def _write_png(path: Path, frames: Sequence[Image], fps: float) -> None:
    img = frames[0] if len(frames) == 1 else contact_sheet(frames)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), img):
            raise RenderError(f"{path}: OpenCV could not write the PNG")


WRITERS: Registry[Callable[[Path, Sequence[Image], float], None]] = Registry("output format")
"""File suffix -> writer."""
WRITERS.register(".mp4", _write_mp4)
WRITERS.register(".gif", _write_gif)
WRITERS.register(".png", _write_png)


def write_frames(path: str | Path, frames: Sequence[Image], fps: float = 7.4) -> Path:
    """Write frames to ``path``; the suffix picks the format (``.mp4``, ``.gif``, ``.png``)."""
    p = Path(path)
    if not frames:
        raise RenderError(f"{p}: no frames to write")
    try:
        writer = WRITERS.get(p.suffix.lower())
    except Exception as exc:
        raise RenderError(f"{p}: {exc}") from None
    p.parent.mkdir(parents=True, exist_ok=True)
    writer(p, frames, fps)
    return p
