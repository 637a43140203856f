"""Typed configuration of the sensor layer: ``SensorsConfig`` (camera rig, LiDAR, association, fusion)
and ``V2VConfig`` (equipment, broadcast rate, channel).

The simulate config (owned by ``cosim``) embeds these as its ``sensors`` and ``v2v`` sections, so every
field can be set with ``--set sensors.lidar.dropout=0.05`` or ``--set v2v.channel.loss=0.1``; the camera
rig by preset name (``--set sensors.cameras=qcar_csi_360``) or as a YAML list of cameras.
All models are frozen and reject unknown keys. Units are in the field names; angles are radians.

Where the defaults come from:
    * cameras: the presets of :data:`CAMERA_PRESETS` and :data:`RIGS` (sources in their docstrings);
      the default rig is the QCar's front CSI camera (README, "Camera rig", says why);
    * LiDAR: Slamtec RPLIDAR A2 datasheet (0.45 deg resolution at 10 Hz, 0.15-12 m, ~1 % range accuracy);
    * V2V channel: IEEE 802.11p at 5.9 GHz (free-space reference loss at 1 m, 20 dBm transmit power,
      -89 dBm sensitivity as in Veins' defaults), Veins' SimpleObstacleShadowing (9 dB per wall,
      0.4 dB per metre inside a building);
    * QCar geometry: :mod:`core.qcar` (body size and wheelbase, from the Quanser QCar user manual).
"""

from __future__ import annotations

import functools
import math
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from sightline.core.config import FrozenModel
from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_WHEELBASE_M

MAX_HALF_FOV_RAD = math.radians(89.0)
"""Largest horizontal half field of view of one camera: the sensor geometry works in front of the
camera's optical centre (a wider view needs several cameras, as :data:`RIGS` ``qcar_csi_360``)."""


class CameraConfig(FrozenModel):
    """One camera on the ego (optical axis along the mount yaw, level): OpenCV's pinhole model with
    Brown-Conrady distortion, or its fisheye (equidistant, ``cv2.fisheye``) model. The defaults are the
    D435 colour stream (:data:`CAMERA_PRESETS` ``d435_rgb``)."""

    name: str = "camera"
    """Label of the camera (the preset it came from, or the user's), for reports and errors."""
    lens: Literal["pinhole", "fisheye"] = "pinhole"
    """``pinhole``: ``cv2.projectPoints`` with ``distortion`` as (k1, k2, p1, p2[, k3[, k4, k5, k6]]);
    ``fisheye``: ``cv2.fisheye.projectPoints``, image radius ``f * theta_d`` with ``theta_d = theta (1 +
    k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)`` and ``distortion`` as (k1, k2, k3, k4) (all
    zero: the ideal equidistant lens). Eqs. (2)-(3) apply to the undistorted box either way."""
    forward_m: float = 0.2
    """Mount position ahead of the ego body centre; the QCar's RealSense sits at the front bumper
    (half the QCar's 0.425 m body length, :data:`core.qcar.QCAR_LENGTH_M`, rounded)."""
    lateral_m: float = 0.0
    """Mount position to the left of the body centre (the QCar camera is on the centreline)."""
    height_m: float = 0.15
    """Optical centre above the ground, estimated from the QCar's front camera bracket."""
    yaw_rad: float = 0.0
    """Optical axis relative to the ego heading, counter-clockwise positive (0 = looking forward)."""
    fx_px: float = Field(615.0, gt=0)
    """Horizontal focal length: RealSense D435 RGB at 640x480 (factory intrinsics ~615 px)."""
    fy_px: float = Field(615.0, gt=0)
    """Vertical focal length (eq. 2's f_y); as fx_px."""
    cx_px: float = 320.0
    """Principal point column (eq. 3's c_ix): image centre of the 640 px wide stream."""
    cy_px: float = 240.0
    """Principal point row: image centre of the 480 px high stream."""
    width_px: int = Field(640, gt=0)
    """Image width."""
    height_px: int = Field(480, gt=0)
    """Image height."""
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    """OpenCV distortion coefficients of the lens model (see ``lens``); the D435 colour stream reports
    a Brown-Conrady model with all-zero coefficients."""
    max_range_m: float = Field(10.0, gt=0)
    """Detector range: beyond it the 0.182 m tall QCar is under ~11 px tall, where a YOLO detector on
    640x480 images stops finding it."""
    target_height_m: float = Field(QCAR_HEIGHT_M, gt=0)
    """Eq. (2)'s H_real: the QCar's height from the manufacturer (:data:`core.qcar.QCAR_HEIGHT_M`)."""
    samples_per_face: int = Field(5, ge=2)
    """Sample points along each camera-facing side of the target footprint (ends included) whose
    sight lines decide the visible fraction."""
    min_visible_fraction: float = Field(0.5, ge=0, le=1)
    """Visible fraction at which detection becomes likely; with noise off, detected iff reached."""
    visible_fraction_slope: float = Field(0.1, gt=0)
    """Width of the logistic step of detection probability around ``min_visible_fraction``."""
    min_bbox_height_px: float = Field(6.0, ge=0)
    """Boxes shorter than this are never detected with noise on (YOLO's smallest anchors)."""
    bbox_height_scale_px: float = Field(6.0, gt=0)
    """Detection probability rises as 1 - exp(-(h - min_bbox_height_px) / scale) with box height h."""
    max_detection_probability: float = Field(0.98, ge=0, le=1)
    """Detection probability of a fully visible, large target (2 % missed detections)."""
    bbox_noise_px: float = Field(2.0, ge=0)
    """Standard deviation of the Gaussian jitter on each bbox edge (typical YOLO localisation error)."""

    @model_validator(mode="after")
    def _lens(self) -> CameraConfig:
        n = len(self.distortion)
        if self.lens == "pinhole" and n not in (4, 5, 8):
            raise ValueError(f"distortion: a pinhole lens needs 4, 5 or 8 OpenCV coefficients, got {n}")
        if self.lens == "fisheye" and n != 4:
            raise ValueError(f"distortion: a fisheye lens needs 4 coefficients (k1..k4), got {n}")
        left, right = self.fov_half_angles_rad
        if not (0.0 < left <= MAX_HALF_FOV_RAD and 0.0 < right <= MAX_HALF_FOV_RAD):
            raise ValueError(
                f"cx_px/fx_px: horizontal half field of view {math.degrees(left):.1f} / "
                f"{math.degrees(right):.1f} deg; each side must be in (0, "
                f"{math.degrees(MAX_HALF_FOV_RAD):.0f}] deg (use several cameras for a wider view)"
            )
        return self

    @functools.cached_property
    def fov_half_angles_rad(self) -> tuple[float, float]:
        """(left, right) half angles of the horizontal FOV from the optical axis: the angles whose
        image lies on the left (column 0) and right (column ``width_px``) image borders, on the image's
        horizontal through the principal point. Pinhole: atan(cx / fx) and atan((width - cx) / fx)
        (distortion not counted, as before); fisheye: the inverse of ``theta_d(theta) = r / fx``."""
        left, right = self.cx_px / self.fx_px, (self.width_px - self.cx_px) / self.fx_px
        if self.lens == "pinhole":
            return math.atan(left), math.atan(right)
        return fisheye_angle(left, self.distortion), fisheye_angle(right, self.distortion)


def fisheye_theta_d(theta_rad: float, k: tuple[float, ...]) -> float:
    """OpenCV's fisheye distortion: ``theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``."""
    t2 = theta_rad * theta_rad
    return theta_rad * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))


def fisheye_angle(theta_d: float, k: tuple[float, ...]) -> float:
    """The ray angle (rad, from the optical axis) a fisheye maps to the normalised image radius
    ``theta_d`` (the inverse of :func:`fisheye_theta_d`, by bisection on [0, pi/2], where it is taken
    to be increasing); pi/2 when the lens maps no angle below pi/2 that far out."""
    if theta_d <= 0.0:
        return 0.0
    lo, hi = 0.0, 0.5 * math.pi
    if fisheye_theta_d(hi, k) <= theta_d:
        return hi
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if fisheye_theta_d(mid, k) < theta_d:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


_CSI_FOV_RAD = math.radians(160.0)
_CSI_F_PX = 410.0 / (0.5 * _CSI_FOV_RAD)

CAMERA_PRESETS: dict[str, dict[str, Any]] = {
    "d435_rgb": {},
    "qcar_csi_front": {
        "name": "qcar_csi_front",
        "lens": "fisheye",
        "forward_m": 0.19,
        "lateral_m": 0.0,
        "height_m": 0.16,
        "yaw_rad": 0.0,
        "fx_px": _CSI_F_PX,
        "fy_px": _CSI_F_PX,
        "cx_px": 410.0,
        "cy_px": 205.0,
        "width_px": 820,
        "height_px": 410,
        "distortion": (0.0, 0.0, 0.0, 0.0),
        "max_range_m": 8.0,
    },
}
"""Named cameras (fields that differ from :class:`CameraConfig`'s defaults):

- ``d435_rgb``: the Intel RealSense D435 colour stream at 640x480 as mounted on the QCar (Quanser:
  "an Intel D435 RGBD camera"; QLabs renders its RGB at 640x480): factory intrinsics fx = fy ~ 615 px,
  principal point at the image centre, negligible distortion: a 55 deg horizontal field of view.
- ``qcar_csi_front``: the front one of the QCar's four wide-angle CSI cameras (Quanser: "360 degree
  camera view via four wide-angle 8MP cameras"; QLabs renders each at 820x410). Quanser publishes no
  intrinsics; the lens is taken as an ideal equidistant fisheye with a 160 deg horizontal field of view
  (the wide-angle IMX219 modules of this kind; four of them then overlap by 20 deg each side, a 360 deg
  view), so f = 410 px / 80 deg = 293.6 px, principal point at the image centre (vertical half field of
  view 40 deg). Mounted on the front bumper, on the centreline, 0.16 m up (estimated from the QCar's
  drawings). ``max_range_m`` 8 m: there the 0.182 m tall QCar is f H / d = 6.7 px tall, at YOLO's
  smallest anchors (``min_bbox_height_px``); with noise on, the detector's size term fades detection
  out before that (probability 0.5 at about 5 m).
"""


def camera_preset(name: str, **overrides: Any) -> CameraConfig:
    """The :data:`CAMERA_PRESETS` camera ``name`` with ``overrides``; an unknown name is a ``ValueError``
    listing the valid ones."""
    if name not in CAMERA_PRESETS:
        raise ValueError(f"unknown camera preset {name!r}; valid: {', '.join(sorted(CAMERA_PRESETS))}")
    return CameraConfig.model_validate({"name": name, **CAMERA_PRESETS[name], **overrides})


def _csi(name: str, yaw_deg: float, forward_m: float, lateral_m: float) -> dict[str, Any]:
    return {
        **CAMERA_PRESETS["qcar_csi_front"],
        "name": name,
        "yaw_rad": math.radians(yaw_deg),
        "forward_m": forward_m,
        "lateral_m": lateral_m,
    }


RIGS: dict[str, tuple[dict[str, Any], ...]] = {
    "qcar_csi_front": (CAMERA_PRESETS["qcar_csi_front"],),
    "qcar_csi_360": (
        _csi("qcar_csi_front", 0.0, 0.19, 0.0),
        _csi("qcar_csi_left", 90.0, 0.0, 0.09),
        _csi("qcar_csi_back", 180.0, -0.19, 0.0),
        _csi("qcar_csi_right", -90.0, 0.0, -0.09),
    ),
    "d435_rgb": ({"name": "d435_rgb"},),
}
"""Named camera rigs (lists of :data:`CAMERA_PRESETS` cameras):

- ``qcar_csi_front`` (the default): the QCar's front CSI camera alone: one forward-facing RGB camera,
  the paper's setting (section III: "an ego-facing RGB monocular camera" for "frontal semantic
  perception"), wide enough to see a crossing car on a collision course (which keeps a bearing near
  45 deg).
- ``qcar_csi_360``: all four CSI cameras (front, left, back, right; each 160 deg, mounted on the body
  outline), the QCar's 360 deg view.
- ``d435_rgb``: the D435 colour stream alone (55 deg): the earlier default, kept for comparison.
"""

DEFAULT_RIG = "qcar_csi_front"


def rig_cameras(name: str) -> tuple[CameraConfig, ...]:
    """The cameras of rig ``name``; an unknown name is a ``ValueError`` listing the valid ones."""
    if name not in RIGS:
        raise ValueError(f"unknown camera rig {name!r}; valid: {', '.join(sorted(RIGS))}")
    return tuple(CameraConfig.model_validate(c) for c in RIGS[name])


class LidarConfig(FrozenModel):
    """360 deg planar scanner on the ego; the scan plane is assumed to cut every vehicle box."""

    forward_m: float = 0.0
    """Mount position ahead of the body centre (the QCar's RPLIDAR sits on the roof, centred)."""
    lateral_m: float = 0.0
    """Mount position to the left of the body centre."""
    yaw_rad: float = 0.0
    """Angle of the scanner's zero ray relative to the ego heading, counter-clockwise."""
    angular_resolution_rad: float = Field(math.radians(0.45), gt=0)
    """Ray spacing: RPLIDAR A2 at 10 Hz, 0.45 deg (800 rays per scan)."""
    min_range_m: float = Field(0.15, ge=0)
    """Blind zone of the RPLIDAR A2."""
    max_range_m: float = Field(12.0, gt=0)
    """RPLIDAR A2M8 maximum range."""
    rate_hz: float = Field(10.0, gt=0)
    """Scan rate (informational: one complete scan is taken at every sensor frame, no rotation skew)."""
    range_noise_frac: float = Field(0.01, ge=0)
    """Range noise standard deviation as a fraction of range (datasheet: 1 % accuracy)."""
    range_noise_floor_m: float = Field(0.002, ge=0)
    """Range-independent noise standard deviation, combined in quadrature with the fractional term."""
    dropout: float = Field(0.01, ge=0, le=1)
    """Probability that a ray returns no echo."""
    cluster_gap_m: float = Field(0.15, ge=0)
    """Fixed part of the Euclidean break distance between consecutive returns."""
    cluster_gap_factor: float = Field(3.0, ge=0)
    """Adaptive part of the break distance, times range x ray spacing (Borges-Aldon style)."""
    max_missing_rays: int = Field(2, ge=0)
    """Consecutive no-return rays tolerated inside one cluster (dropouts)."""
    orphan_gap_m: float = Field(0.45, ge=0)
    """A lone return on the ray next to a cluster's end joins it when this close (a box side seen at
    grazing incidence); about one QCar length."""
    min_cluster_points: int = Field(2, ge=1)
    """Smaller clusters are discarded."""

    @property
    def n_rays(self) -> int:
        """Rays per scan, round(2 pi / resolution)."""
        return round(2.0 * math.pi / self.angular_resolution_rad)


class AssociationConfig(FrozenModel):
    """Camera detection <-> LiDAR cluster gating and rectangle fitting."""

    gate_distance_m: float = Field(0.6, gt=0)
    """Fixed distance gate; covers eq. 2 measuring the near face (up to half a length from the centre)."""
    gate_distance_frac: float = Field(0.25, ge=0)
    """Extra distance gate as a fraction of the LiDAR distance (eq. 2's error grows with range)."""
    gate_bearing_rad: float = Field(0.12, gt=0)
    """Bearing gate (~7 deg): camera bearing is to the box centre in the image."""
    max_cluster_extent_m: float = Field(0.7, gt=0)
    """Clusters wider than this (walls) are not vehicle candidates; QCar diagonal is 0.47 m."""
    max_centre_ambiguity_m: float = Field(0.005, ge=0)
    """A matched cluster whose box fit leaves the centre more uncertain than this (fewer than 3 points,
    a side hidden behind an occluder, length and width both fitting, too few rays on a far target:
    :func:`sensors.kernels.fit_box`) is not accepted as an association, so the frame falls
    back to ``coop`` instead of yielding a wrong ``ego`` feature. The bound is geometric (noise-free
    points); the estimate is the middle of the feasible interval, so its error is typically far below
    it. Relative motion differences two fits, so at 0.3 m/s relative speed (4 cm per 7.4 Hz frame)
    a 5 % speed tolerance needs centres good to a few millimetres: 5 mm keeps noise-free frame-to-frame
    speed within 1.5 % and heading within 1.5 deg on 150 cross4 runs (1.5 cm: up to 11 %). Applied
    with ``sensors.noise`` off only: with noise the range noise (1 % of range, centimetres) is above
    this scale and defeats the noise-free feasibility tests the bound rests on, so there only
    ``min_fit_points`` applies."""
    min_fit_points: int = Field(3, ge=1)
    """A matched cluster with fewer points is not accepted as an association: with two points the box
    orientation is not determined (they may lie on two sides)."""
    background_gap_m: float = Field(0.01, ge=0)
    """LiDAR points closer than this to a mapped building outline (plus three range-noise standard
    deviations with noise on) are static background; a cluster made mostly of them is not a vehicle
    candidate. Vehicles keep to the roads, well clear of building walls."""
    line_tolerance_m: float = Field(0.01, gt=0)
    """Point-to-face distance counted as on a face when fitting the rectangle (noise off: 1 mm used)."""


class FusionConfig(FrozenModel):
    """Eq. (11) mode selection."""

    max_age_s: float = Field(0.5, ge=0)
    """A V2V message older than this no longer supports ``coop`` mode (5 missed 10 Hz broadcasts)."""
    camera_hold_s: float = Field(1.0, ge=0)
    """Track maintenance: a target that was in ``ego`` mode on the previous frame, with a camera
    detection associated no longer ago than this, stays in ``ego`` mode on a LiDAR cluster gated around
    its predicted position when the camera misses it (a tracker coasting on its second sensor:
    confirmed by the camera, updated by either). 1.0 s is about 7 frames at 7.4 Hz: with the
    detector's 50 % detection probability at 5 m, seven misses in a row happen 0.8 % of the time.
    0 gives the paper's strict per-frame rule (camera and LiDAR on every frame), under which a far
    target that the camera finds on half the frames yields a relative speed on a quarter of them."""


class SensorsConfig(FrozenModel):
    """The ``sensors`` section of the simulate config."""

    cameras: tuple[CameraConfig, ...] = Field(default_factory=lambda: rig_cameras(DEFAULT_RIG))
    """The camera rig: each camera's mount, intrinsics, lens and detection model. In a config: a rig
    name of :data:`RIGS`, or a list whose items are a :data:`CAMERA_PRESETS` name, a camera mapping, or
    a mapping with ``preset: NAME`` and the fields to change. A target seen by several cameras of one
    ego gives one detection (:class:`sensors.camera.CameraRig`)."""
    lidar: LidarConfig = LidarConfig()
    """2D LiDAR mount, scan and segmentation."""
    association: AssociationConfig = AssociationConfig()
    """Camera-LiDAR association gates and rectangle fit."""
    fusion: FusionConfig = FusionConfig()
    """Mode selection."""
    noise: bool = True
    """False: no camera jitter or misses (detected iff visible fraction >= threshold), no LiDAR noise or
    dropout, and the V2V channel treated as ideal (each frame's state delivered at that frame)."""

    @field_validator("cameras", mode="before")
    @classmethod
    def _rig(cls, value: Any) -> Any:
        if isinstance(value, str):
            return rig_cameras(value)
        if isinstance(value, (list, tuple)):
            out = []
            for item in value:
                if isinstance(item, str):
                    item = camera_preset(item)
                elif isinstance(item, dict) and "preset" in item:
                    rest = {k: v for k, v in item.items() if k != "preset"}
                    item = camera_preset(str(item["preset"]), **rest)
                out.append(item)
            return tuple(out)
        return value

    @field_validator("cameras")
    @classmethod
    def _not_empty(cls, value: tuple[CameraConfig, ...]) -> tuple[CameraConfig, ...]:
        if not value:
            raise ValueError("needs at least one camera (a rig name or a list of cameras)")
        return value

    @property
    def max_camera_range_m(self) -> float:
        """The longest detector range of the rig's cameras."""
        return max(c.max_range_m for c in self.cameras)


class PathLossConfig(FrozenModel):
    """Log-distance path loss and the margin -> delivery-probability curve."""

    enabled: bool = True
    """Switch the path-loss part of the realistic channel."""
    tx_power_dbm: float = 20.0
    """Transmit power: 100 mW, typical 802.11p OBU."""
    reference_loss_db: float = 47.86
    """Loss at 1 m: free space at 5.9 GHz, 20 log10(4 pi / lambda)."""
    exponent: float = Field(2.0, gt=0)
    """Path-loss exponent (2 = free space, as Veins' SimplePathlossModel default)."""
    sensitivity_dbm: float = -89.0
    """Receiver sensitivity (Veins' 802.11p default minimum power level)."""
    curve: Literal["logistic", "q", "step"] = "logistic"
    """Margin -> delivery probability: logistic 1/(1+exp(-m/s)), Gaussian-fading Q-function Phi(m/s),
    or a hard step at 0 dB margin."""
    curve_scale_db: float = Field(3.0, gt=0)
    """s above: logistic width, or the log-normal fading standard deviation for ``q``."""
    distance_scale: float = Field(1.0, gt=0)
    """Multiplies geometric distances before the path loss and in-building metres (10 models a
    1/10-scale QCar world at full-size radio ranges)."""


class ShadowingConfig(FrozenModel):
    """Veins' SimpleObstacleShadowing from the building footprints."""

    enabled: bool = True
    """Switch building shadowing."""
    per_wall_db: float = Field(9.0, ge=0)
    """Attenuation per building wall crossed by the line of sight (Veins default beta = 9 dB)."""
    per_m_db: float = Field(0.4, ge=0)
    """Attenuation per metre travelled inside buildings (Veins default gamma = 0.4 dB/m)."""


class LatencyConfig(FrozenModel):
    """Delivery delay = fixed + uniform(0, jitter)."""

    enabled: bool = True
    """Switch latency (off: delivered at generation time)."""
    fixed_s: float = Field(0.002, ge=0)
    """Fixed part: 802.11p channel access plus stack processing, ~2 ms."""
    jitter_s: float = Field(0.002, ge=0)
    """Width of the uniform random part (contention/back-off)."""


class ChannelConfig(FrozenModel):
    """V2V channel: ``ideal`` (the paper's abstraction) or ``realistic``."""

    model: Literal["ideal", "realistic"] = "ideal"
    """``ideal``: at every perception frame each equipped vehicle's state of that frame is received at
    once (the paper: received within the perception pipeline's temporal resolution, no delay, loss or
    synchronization error); it ignores ``rate_hz`` and every part below. ``realistic``: ``rate_hz``
    broadcasts on each sender's own phase, through the enabled parts below (all off: the asynchronous
    schedule alone, messages up to 1 / rate_hz old at a frame)."""
    path_loss: PathLossConfig = PathLossConfig()
    """Log-distance path loss with a sensitivity threshold."""
    shadowing: ShadowingConfig = ShadowingConfig()
    """Building obstacle shadowing."""
    latency: LatencyConfig = LatencyConfig()
    """Delivery delay."""
    loss: float = Field(0.0, ge=0, le=1)
    """Extra independent random loss probability per message (0: losses come from the link budget)."""


class V2VConfig(FrozenModel):
    """The ``v2v`` section of the simulate config."""

    penetration: float = Field(1.0, ge=0, le=1)
    """Probability that a vehicle is equipped, drawn once per run per vehicle (1 = the paper)."""
    rate_hz: float = Field(10.0, gt=0)
    """Broadcast rate of each equipped vehicle on the realistic channel (ETSI CAM / SAE BSM nominal
    10 Hz); the ideal channel delivers every perception frame's state instead."""
    rear_axle_offset_m: float = Field(0.5 * QCAR_WHEELBASE_M, ge=0)
    """Broadcast position is the rear axle, this far behind the body centre: half the QCar's 0.256 m
    wheelbase, with the axles symmetric about the centre."""
    receiver_must_be_equipped: bool = True
    """An unequipped ego cannot receive (both ends need an OBU); False: only the sender's equipment counts."""
    extrapolation: Literal["cv", "ca", "twist", "ctrv", "hold"] = "twist"
    """How the latest message is carried to the frame time (see :mod:`sensors.v2v`): rigid-body
    motion (SE(2) twist per metre of the last two messages, constant acceleration from their speed
    change; default), constant acceleration along the broadcast heading, constant velocity along it,
    constant turn rate from the last two messages' unwrapped headings, or none."""
    channel: ChannelConfig = ChannelConfig()
    """Delivery model."""
