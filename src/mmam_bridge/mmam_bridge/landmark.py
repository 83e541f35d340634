"""The camera's landmark: rendering (the emulated camera) and finding it (the vision node).
Pure: numpy and OpenCV (no rclpy).

The landmark is a bright disc on the beam tip seen against a dark background by a camera
looking along the beam's bending plane: the tip position y maps to the image column
``u = u0 + px_per_m · y`` (the bridge calibration's camera section; a homography would replace
this for an oblique camera). The stated camera (docs/hardware_protocol.md "Camera"): 640 × 480
mono 8-bit, 0.5 mm per pixel (2000 px/m, a 320 mm field), landmark radius 8 px (4 mm), optical
blur sigma 1 px, sensor noise 3 grey levels rms.

:func:`find_landmark`: the background level and noise from the image (median and MAD of every
4th pixel each way: robust to the small landmark), threshold at background + max(10 noise rms,
``min_contrast``) (or a fixed ``threshold``), keep the connected components whose area is within
``[min_area, max_area]`` px and take the largest; its position is the background-subtracted
intensity-weighted centroid over the component's bounding box grown by 3 px (sub-pixel). No
component in range: not found (``valid = false`` downstream), never a guess; a hot pixel or
noise is no landmark (too small, or below the contrast).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TypeAlias

import cv2
import numpy as np
from numpy.typing import NDArray

from mmam_bridge.errors import BridgeError

__all__ = ["CameraModel", "Landmark", "render_landmark", "find_landmark", "image_to_array"]

Image: TypeAlias = NDArray[np.uint8]


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """The emulated camera (module docstring); lengths in pixels, levels in grey values."""

    width: int = 640
    height: int = 480
    radius_px: float = 8.0
    blur_sigma_px: float = 1.0
    noise_grey: float = 3.0
    background: float = 20.0
    landmark: float = 220.0
    row_px: float = 240.0

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 8192 and 16 <= self.height <= 8192):
            raise BridgeError(f"width, height: expected 16..8192 px, got {self.width} x {self.height}")
        for name in ("radius_px", "blur_sigma_px", "noise_grey"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise BridgeError(f"{name}: expected a finite number >= 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class Landmark:
    """A found landmark: centroid [px] (column u, row v) and its area [px]."""

    u_px: float
    v_px: float
    area_px: int


def render_landmark(camera: CameraModel, u_px: float | None, rng: np.random.Generator) -> Image:
    """An 8-bit image of the landmark centred at column ``u_px`` (None: not in view, a dropout).

    The disc is drawn with 4 × 4 supersampling (its edge is partial pixels) and blurred in a
    patch around it (the background is uniform), then the whole image is noised, rounded and
    clipped to 0..255.
    """
    h, w = camera.height, camera.width
    img = np.full((h, w), camera.background, dtype=np.float32)
    if u_px is not None:
        if not math.isfinite(u_px):
            raise BridgeError(f"u_px: expected a finite column, got {u_px!r}")
        r = camera.radius_px
        pad = int(math.ceil(r + 4 * camera.blur_sigma_px + 2))  # the blurred disc ends inside the patch
        u0, u1 = max(0, int(u_px) - pad), min(w, int(u_px) + pad + 1)
        v0, v1 = max(0, int(camera.row_px) - pad), min(h, int(camera.row_px) + pad + 1)
        if u1 > u0 and v1 > v0:
            ss = 4
            offsets = (np.arange(ss) + 0.5) / ss - 0.5
            us = np.arange(u0, u1)[None, :, None, None] + offsets[None, None, None, :]
            vs = np.arange(v0, v1)[:, None, None, None] + offsets[None, None, :, None]
            inside = ((us - u_px) ** 2 + (vs - camera.row_px) ** 2 <= r * r).mean(axis=(2, 3))
            patch = (camera.background + (camera.landmark - camera.background) * inside).astype(np.float32)
            if camera.blur_sigma_px > 0:
                patch = cv2.GaussianBlur(patch, (0, 0), camera.blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
            img[v0:v1, u0:u1] = patch
    if camera.noise_grey > 0:
        # OpenCV's generator (4x faster than numpy's here), seeded from ``rng``: reproducible.
        cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        noise = np.empty((h, w), np.float32)
        cv2.randn(noise, np.array([0.0]), np.array([camera.noise_grey]))
        img += noise
    # Round and saturate to 0..255 (convertScaleAbs: |x| rounded, saturated; x >= 0 after the clip).
    out: Image = np.asarray(cv2.convertScaleAbs(np.maximum(img, 0.0)), dtype=np.uint8)
    return out


def find_landmark(image: Image, *, min_area: int = 50, max_area: int = 2000,
                  threshold: float | None = None, min_contrast: float = 50.0) -> Landmark | None:
    """The landmark's sub-pixel centroid, or None if none is found (module docstring).

    Raises
    ------
    BridgeError
        If ``image`` is not a 2-D uint8 array.
    """
    if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
        raise BridgeError("image: expected a 2-D uint8 array (mono8)")
    sample = image[::4, ::4].astype(np.float64)  # background statistics from 1/16 of the pixels
    background = float(np.median(sample))
    sigma = 1.4826 * float(np.median(np.abs(sample - background)))  # noise rms (MAD, robust to the landmark)
    if threshold is None:
        level = background + max(10.0 * sigma, min_contrast)
    else:
        level = float(threshold)
    _, mask = cv2.threshold(image, level, 255, cv2.THRESH_BINARY)
    n, _labels, stats, _centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    best = None
    for i in range(1, n):
        area = int(stats[i, cv2.CC_STAT_AREA])
        if min_area <= area <= max_area and (best is None or area > int(stats[best, cv2.CC_STAT_AREA])):
            best = i
    if best is None:
        return None
    x, y, bw, bh = (int(stats[best, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                    cv2.CC_STAT_HEIGHT))
    pad = 3
    x0, y0 = max(0, x - pad), max(0, y - pad)
    x1, y1 = min(image.shape[1], x + bw + pad), min(image.shape[0], y + bh + pad)
    window = image[y0:y1, x0:x1].astype(np.float64)
    weights = np.clip(window - background, 0.0, None)
    weights[weights < 0.1 * (level - background)] = 0.0  # noise in the corners of the box
    total = float(weights.sum())
    if total <= 0:
        return None
    cols = np.arange(x0, x1, dtype=np.float64)
    rows = np.arange(y0, y1, dtype=np.float64)
    u = float((weights.sum(axis=0) * cols).sum() / total)
    v = float((weights.sum(axis=1) * rows).sum() / total)
    return Landmark(u, v, int(stats[best, cv2.CC_STAT_AREA]))


def image_to_array(height: int, width: int, encoding: str, step: int, data: bytes) -> Image:
    """A sensor_msgs/Image's fields -> a 2-D uint8 array (mono8 only).

    Raises
    ------
    BridgeError
        For another encoding or inconsistent sizes.
    """
    if encoding != "mono8":
        raise BridgeError(f"image encoding: only mono8 is supported, got {encoding!r}")
    if height <= 0 or width <= 0 or step < width or len(data) < step * height:
        raise BridgeError(f"image: {len(data)} bytes do not hold {height} rows of step {step} (width {width})")
    arr = np.frombuffer(bytes(data), dtype=np.uint8, count=step * height).reshape(height, step)
    return np.ascontiguousarray(arr[:, :width])
