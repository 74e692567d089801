"""Static RGB-D camera with RealSense D415-like intrinsics, rendered by TinyRenderer."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class CameraConfig:
    width: int = 640
    height: int = 480
    fx: float = 615.0  # D415 colour stream at 640x480: about 69 x 42 degrees field of view
    fy: float = 615.0
    cx: float = 320.0
    cy: float = 240.0
    position: tuple[float, float, float] = (1.12, 0.0, 0.72)
    target: tuple[float, float, float] = (0.5, 0.06, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    near: float = 0.1
    far: float = 3.0

    @property
    def intrinsics(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraImage:
    """One frame. ``depth`` is metric (metres along the optical axis); ``segmentation``
    holds PyBullet body ids and is privileged: only oracles and training labels may read it."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metres
    segmentation: np.ndarray = field(repr=False)  # (H, W) int32 body id, -1 background
    intrinsics: np.ndarray = field(repr=False)  # (3, 3)
    extrinsics: np.ndarray = field(repr=False)  # (4, 4) camera-to-world, OpenCV axes


def look_at(position, target, up) -> np.ndarray:
    """Camera-to-world transform with OpenCV axes (x right, y down, z forward)."""
    position, target, up = (np.asarray(v, dtype=float) for v in (position, target, up))
    z = target - position
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, position
    return pose


class Camera:
    def __init__(self, client, config: CameraConfig | None = None):
        self.p = client
        self.cfg = config or CameraConfig()
        c = self.cfg
        self.extrinsics = look_at(c.position, c.target, c.up)
        self.view = self.p.computeViewMatrix(c.position, c.target, c.up)
        # OpenGL projection from pinhole intrinsics (principal point at the image centre).
        fov_y = 2.0 * np.degrees(np.arctan(c.height / (2.0 * c.fy)))
        self.projection = self.p.computeProjectionMatrixFOV(fov_y, c.width / c.height, c.near, c.far)

    def render(self) -> CameraImage:
        c = self.cfg
        _, _, rgba, zbuf, seg = self.p.getCameraImage(
            c.width,
            c.height,
            self.view,
            self.projection,
            shadow=0,
            renderer=self.p.ER_TINY_RENDERER,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(c.height, c.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(c.height, c.width)
        depth = c.far * c.near / (c.far - (c.far - c.near) * zbuf)
        seg = np.asarray(seg, dtype=np.int32).reshape(c.height, c.width)
        body = np.where(seg >= 0, seg, -1).astype(np.int32)
        return CameraImage(
            rgb=np.ascontiguousarray(rgba[..., :3]),
            depth=depth.astype(np.float32),
            segmentation=body,
            intrinsics=c.intrinsics,
            extrinsics=self.extrinsics.copy(),
        )


def depth_to_points(
    depth: np.ndarray, intrinsics: np.ndarray, extrinsics: np.ndarray, pixels: np.ndarray | None = None
) -> np.ndarray:
    """Back-project a metric depth image to world points, (H, W, 3); with ``pixels`` (flat
    pixel indices) only those, (len(pixels), 3), the same floats."""
    pose = np.asarray(extrinsics, dtype=float)
    rays = _world_rays(depth.shape, np.asarray(intrinsics, dtype=float).tobytes(), pose.tobytes())
    if pixels is None:
        return depth[..., None] * rays + pose[:3, 3]
    return depth.reshape(-1)[pixels, None] * rays.reshape(-1, 3)[pixels] + pose[:3, 3]


def world_ray_planes(shape: tuple[int, int], intrinsics: np.ndarray, extrinsics: np.ndarray) -> np.ndarray:
    """(3, H * W) the rays of :func:`depth_to_points` as one contiguous row per world axis: a
    projection computes x and y for every pixel and z only for those that land in the workspace."""
    k = np.asarray(intrinsics, dtype=float).tobytes()
    return _ray_planes(tuple(shape), k, np.asarray(extrinsics, dtype=float).tobytes())


@lru_cache(maxsize=4)
def _ray_planes(shape: tuple[int, int], intrinsics: bytes, extrinsics: bytes) -> np.ndarray:
    planes = np.ascontiguousarray(_world_rays(shape, intrinsics, extrinsics).reshape(-1, 3).T)
    planes.setflags(write=False)
    return planes


@lru_cache(maxsize=4)
def _world_rays(shape: tuple[int, int], intrinsics: bytes, extrinsics: bytes) -> np.ndarray:
    """(H, W, 3) world direction of each pixel per metre of depth, kept per camera: a decision
    back-projects the same camera's images several times."""
    k = np.frombuffer(intrinsics).reshape(3, 3)
    pose = np.frombuffer(extrinsics).reshape(4, 4)
    h, w = shape
    # Pixel centres sit at half-integer coordinates, as in OpenGL rasterisation.
    u, v = np.meshgrid(np.arange(w, dtype=np.float64) + 0.5, np.arange(h, dtype=np.float64) + 0.5)
    cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    rays = cam @ pose[:3, :3].T
    rays.setflags(write=False)
    return rays
