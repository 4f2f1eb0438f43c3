"""
Synthetic overhead-camera images of a floor with markers, with exact ground truth.

The floor (grey, low-frequency texture, optional clutter patches) is rendered once through
the floor -> image homography ``H`` and blurred once. Per frame only a window around the
marker is composed: the marker's exact projected outline is filled on a ``supersample``-times
finer grid and box-averaged (``cv2.INTER_AREA``), so edge pixels carry their true coverage
(1/16 steps for the default 4) and the patch centroid is well defined (coverage-weighted
centroid within 0.015 px RMS, 0.04 px worst, of the exact one). That window is
blurred from the unblurred floor, which equals blurring the whole frame because the blur
is linear and the window has a margin of the kernel radius. Lighting (``gain``, ``offset``)
and Gaussian pixel noise are applied in one ``cv2.addWeighted`` over the frame; the noise
is a random crop of a precomputed noise field (independent per pixel, not between frames).
Several markers in one frame (:meth:`SceneRenderer.render_scene`, a team under one camera)
are composed the same way, in one window per marker; windows that share pixels are merged
into one, so a marker never erases its neighbour.

Ground truth (:class:`RenderTruth`): ``centre_px = H (x, y)`` is what a controller needs.
The centroid of a projected disc is not the projection of its centre under perspective;
``patch_centroid_px`` is the exact area centroid of the projected outline, and
``centre_px - patch_centroid_px`` is the perspective bias of any centroid detector. It grows
with ``(marker radius / camera distance)^2`` and the tilt; ``vt-bench-detect`` prints it for
its rig (below 0.03 px for a 4 cm disc seen from 2.5 m at 30 deg tilt).

Marker poses are ``(x, y, phi)``: floor position (m) and heading (rad). A tag's image x
axis (left to right on the printed tag) is laid along the heading.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.vision.aruco import DEFAULT_DICTIONARY, predefined_dictionary

#: Vertices of the polygon that stands for a disc (its centroid is the disc's centre).
_DISC_VERTICES = 64
#: Side of the printed tag image in px per ArUco module.
_TAG_PX_PER_MODULE = 8
#: Margin of the precomputed noise field (px): the per-frame crop offset range.
_NOISE_MARGIN_PX = 61


@dataclass(frozen=True)
class DiscMarker:
    """A flat coloured disc of ``radius_m`` (m) and colour ``colour_bgr``."""

    radius_m: float = 0.04
    colour_bgr: tuple[int, int, int] = (40, 40, 210)


@dataclass(frozen=True)
class TwoColourMarker:
    """Two discs ``separation_m`` apart along the heading: ``front_bgr`` ahead, ``rear_bgr``."""

    radius_m: float = 0.03
    separation_m: float = 0.1
    front_bgr: tuple[int, int, int] = (40, 40, 210)
    rear_bgr: tuple[int, int, int] = (200, 120, 30)


@dataclass(frozen=True)
class ArucoMarker:
    """An ArUco tag: black square of ``side_m`` (m) with a white quiet zone of ``quiet_m``."""

    side_m: float = 0.1
    marker_id: int = 7
    dictionary: str = DEFAULT_DICTIONARY
    quiet_m: float = 0.02


Marker = DiscMarker | TwoColourMarker | ArucoMarker


@dataclass(frozen=True)
class ClutterPatch:
    """A floor patch: ``shape`` 'rect' (``size_m`` = length, width) or 'disc' (radius)."""

    centre_m: tuple[float, float]
    size_m: tuple[float, float]
    colour_bgr: tuple[int, int, int]
    angle_rad: float = 0.0
    shape: str = 'rect'

    @property
    def footprint_radius_m(self) -> float:
        """Radius (m) of a circle about ``centre_m`` that holds the patch."""
        if self.shape == 'disc':
            return float(self.size_m[0])
        return 0.5 * float(np.hypot(*self.size_m))

    def outline_m(self) -> np.ndarray:
        """Floor polygon (N x 2, m)."""
        if self.shape == 'disc':
            return _disc_outline(self.centre_m, self.size_m[0])
        half = 0.5 * np.asarray(self.size_m, dtype=float)
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
        return _rotate(corners, self.angle_rad) + self.centre_m


@dataclass(frozen=True)
class RenderTruth:
    """Ground truth of one frame (px, rad; image heading is ``atan2(dv, du)``)."""

    centre_px: np.ndarray | None
    patch_centroid_px: np.ndarray | None
    heading_rad: float | None
    visible: bool


@dataclass(frozen=True)
class RenderedFrame:
    """A rendered BGR image (``H x W x 3`` uint8) and its ground truth."""

    image: np.ndarray
    truth: RenderTruth


@dataclass(frozen=True)
class SceneFrame:
    """A rendered BGR image of several markers and one ground truth per marker."""

    image: np.ndarray
    truths: tuple[RenderTruth, ...]


def _rotate(points: np.ndarray, angle: float) -> np.ndarray:
    cos, sin = np.cos(angle), np.sin(angle)
    return points @ np.array([[cos, sin], [-sin, cos]])


def _disc_outline(centre: Sequence[float], radius: float) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * np.pi, _DISC_VERTICES, endpoint=False)
    return np.column_stack([np.cos(angles), np.sin(angles)]) * radius + np.asarray(centre)


def polygon_centroid(polygon: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon (N x 2), by the shoelace formula."""
    x, y = polygon[:, 0], polygon[:, 1]
    x_next, y_next = np.roll(x, -1), np.roll(y, -1)
    cross = x * y_next - x_next * y
    area = 0.5 * np.sum(cross)
    return np.array([np.sum((x + x_next) * cross), np.sum((y + y_next) * cross)]) / (6 * area)


def similar_colour_clutter(colour_bgr: Sequence[int], region_m: Sequence[float],
                           count: int = 12, seed: int = 0) -> list:
    """
    Clutter that a colour detector must reject, scattered over ``region_m``.

    ``region_m = (x_min, x_max, y_min, y_max)``. Cycles through: thin stripes and specks of
    the marker's own colour (caught by the HSV threshold, rejected by the shape and area
    gates), discs with the hue shifted by 14..20 OpenCV units (rejected by a threshold a
    few units wide) and a large blob of the marker's colour (rejected by ``max_area_px``).
    """
    rng = np.random.default_rng(seed)
    pixel = np.uint8([[list(colour_bgr)]])
    hsv = cv2.cvtColor(pixel, cv2.COLOR_BGR2HSV)[0, 0].astype(int)
    patches = []
    for index in range(count):
        centre = (rng.uniform(region_m[0], region_m[1]), rng.uniform(region_m[2], region_m[3]))
        kind = index % 4
        if kind == 0:
            patches.append(ClutterPatch(centre, (0.3, 0.012), tuple(colour_bgr),
                                        rng.uniform(0, np.pi)))
        elif kind == 1:
            patches.append(ClutterPatch(centre, (0.006, 0.006), tuple(colour_bgr),
                                        shape='disc'))
        elif kind == 2:
            shift = rng.choice([-1, 1]) * rng.integers(14, 21)
            shifted = np.uint8([[[(hsv[0] + shift) % 180, hsv[1], hsv[2]]]])
            bgr = cv2.cvtColor(shifted, cv2.COLOR_HSV2BGR)[0, 0]
            patches.append(ClutterPatch(centre, (0.04, 0.04), tuple(int(c) for c in bgr),
                                        shape='disc'))
        else:
            patches.append(ClutterPatch(centre, (0.35, 0.25), tuple(colour_bgr),
                                        rng.uniform(0, np.pi)))
    return patches


class SceneRenderer:
    """
    Renders marker poses into ``image_size = (width, height)`` BGR frames through ``H``.

    ``blur_sigma_px`` (Gaussian optics blur, px) and ``noise_sigma`` (grey levels) are fixed
    per renderer because the floor and the noise field are precomputed; ``gain`` and
    ``offset`` (grey levels) may change every frame.
    """

    def __init__(self, homography: np.ndarray, image_size: tuple[int, int] = (640, 480),
                 floor_grey: float = 110.0, texture_amplitude: float = 18.0,
                 clutter: Sequence[ClutterPatch] = (), blur_sigma_px: float = 0.0,
                 noise_sigma: float = 0.0, supersample: int = 4, seed: int = 0) -> None:
        self.camera = GroundPlaneCamera(homography)
        self.width, self.height = (int(side) for side in image_size)
        if self.width < 8 or self.height < 8:
            raise ValueError(f'image_size must be at least 8 x 8 px, got {image_size!r}')
        if blur_sigma_px < 0.0 or noise_sigma < 0.0:
            raise ValueError('blur_sigma_px and noise_sigma must be >= 0')
        if int(supersample) != supersample or supersample < 1:
            raise ValueError(f'supersample must be an integer >= 1, got {supersample!r}')
        self.supersample = int(supersample)
        self.blur_sigma_px = float(blur_sigma_px)
        self._blur_radius = int(np.ceil(3.0 * blur_sigma_px)) if blur_sigma_px > 0 else 0
        self._rng = np.random.default_rng(seed)
        self._tags: dict = {}
        self._sharp = self._floor(floor_grey, texture_amplitude)
        for patch in clutter:
            self._paint(self._sharp, [(self._project(patch.outline_m()), patch.colour_bgr)])
        self.background = self._blur(self._sharp)
        self._noise = None
        if noise_sigma > 0.0:
            shape = (self.height + _NOISE_MARGIN_PX, self.width + _NOISE_MARGIN_PX, 3)
            self._noise = np.clip(np.rint(self._rng.normal(0.0, noise_sigma, shape)),
                                  -127, 127).astype(np.int16)

    def _floor(self, grey: float, amplitude: float) -> np.ndarray:
        coarse = self._rng.normal(0.0, 1.0, (max(self.height // 32, 2), max(self.width // 32, 2)))
        texture = cv2.resize(coarse, (self.width, self.height), interpolation=cv2.INTER_CUBIC)
        fine = self._rng.normal(0.0, 3.0, (self.height, self.width))
        grey_level = grey + amplitude * texture + fine
        # A faint warm tint keeps the floor's hue defined but its saturation low.
        tint = np.array([0.97, 1.0, 1.03])
        return np.clip(grey_level[..., None] * tint, 0, 255).astype(np.uint8)

    def _blur(self, image: np.ndarray) -> np.ndarray:
        if self._blur_radius == 0:
            return image.copy()
        size = 2 * self._blur_radius + 1
        return cv2.GaussianBlur(image, (size, size), self.blur_sigma_px)

    def _project(self, floor_points: np.ndarray) -> np.ndarray:
        return self.camera.project(floor_points)

    def _paint(self, image: np.ndarray, layers: list) -> None:
        """
        Blend polygons / warped textures into ``image`` in place.

        ``layers`` holds ``(polygon_px, colour_bgr)`` or ``(texture, texture_to_image)``,
        where ``texture_to_image`` maps texture pixel coordinates to image px (3x3).
        """
        bounds = _bounds(_layer_corners(layers), 1, image.shape[1], image.shape[0])
        if bounds is None:
            return
        x0, y0, x1, y1 = bounds
        scale = self.supersample
        size = ((x1 - x0) * scale, (y1 - y0) * scale)
        # Image px -> supersampled window px, pixel centres at integers in both grids.
        to_fine = np.array([[scale, 0.0, (0.5 - x0) * scale - 0.5],
                            [0.0, scale, (0.5 - y0) * scale - 0.5], [0.0, 0.0, 1.0]])
        colour = np.zeros((size[1], size[0], 3), np.uint8)
        alpha = np.zeros((size[1], size[0]), np.uint8)
        for first, second in layers:
            if _is_texture((first, second)):
                matrix = to_fine @ second
                cv2.warpPerspective(first, matrix, size, dst=colour, flags=cv2.INTER_NEAREST,
                                    borderMode=cv2.BORDER_TRANSPARENT)
                cv2.warpPerspective(np.full(first.shape[:2], 255, np.uint8), matrix, size,
                                    dst=alpha, flags=cv2.INTER_NEAREST,
                                    borderMode=cv2.BORDER_TRANSPARENT)
            else:
                # fillPoly fills every pixel whose centre is within half a pixel of the
                # polygon (both ends of a span are inclusive): inset it by that half pixel.
                fine = _inset(first @ to_fine[:2, :2].T + to_fine[:2, 2], 0.5)
                points = np.rint(fine * 16).astype(np.int32)[None]
                cv2.fillPoly(colour, points, tuple(int(c) for c in second), shift=4)
                cv2.fillPoly(alpha, points, 255, shift=4)
        window = (x1 - x0, y1 - y0)
        premultiplied = cv2.resize(colour, window, interpolation=cv2.INTER_AREA)
        coverage = cv2.resize(alpha, window, interpolation=cv2.INTER_AREA)
        weight = coverage.astype(np.float32)[..., None] * (1.0 / 255.0)
        # Colour was drawn on black, so its box average is colour times coverage already.
        region = image[y0:y1, x0:x1]
        mixed = region * (1.0 - weight) + premultiplied
        np.copyto(region, np.clip(np.rint(mixed), 0, 255).astype(np.uint8))

    def _tag_texture(self, marker: ArucoMarker) -> np.ndarray:
        key = (marker.dictionary, marker.marker_id, marker.side_m, marker.quiet_m)
        if key not in self._tags:
            dictionary = predefined_dictionary(marker.dictionary)
            modules = dictionary.markerSize + 2
            tag = cv2.aruco.generateImageMarker(dictionary, marker.marker_id,
                                                modules * _TAG_PX_PER_MODULE)
            quiet = round(marker.quiet_m / marker.side_m * modules * _TAG_PX_PER_MODULE)
            tag = cv2.copyMakeBorder(tag, quiet, quiet, quiet, quiet, cv2.BORDER_CONSTANT,
                                     value=255)
            self._tags[key] = cv2.cvtColor(tag, cv2.COLOR_GRAY2BGR)
        return self._tags[key]

    def _layers(self, pose: np.ndarray, marker: Marker) -> tuple[list, np.ndarray]:
        """Layers to paint and the floor outlines whose centroids the detector measures."""
        x, y, phi = pose
        forward = np.array([np.cos(phi), np.sin(phi)])
        if isinstance(marker, DiscMarker):
            outline = self._project(_disc_outline((x, y), marker.radius_m))
            return [(outline, marker.colour_bgr)], [outline]
        if isinstance(marker, TwoColourMarker):
            offset = 0.5 * marker.separation_m * forward
            front = self._project(_disc_outline((x + offset[0], y + offset[1]),
                                                marker.radius_m))
            rear = self._project(_disc_outline((x - offset[0], y - offset[1]),
                                               marker.radius_m))
            return [(front, marker.front_bgr), (rear, marker.rear_bgr)], [front, rear]
        if isinstance(marker, ArucoMarker):
            texture = self._tag_texture(marker)
            side = marker.side_m + 2.0 * marker.quiet_m
            pixels = texture.shape[0]
            # Texture px (col, row) -> tag metres (x along the heading, row across it).
            to_tag = np.array([[side / pixels, 0.0, side * (0.5 / pixels - 0.5)],
                               [0.0, side / pixels, side * (0.5 / pixels - 0.5)],
                               [0.0, 0.0, 1.0]])
            tag_to_floor = np.array([[forward[0], forward[1], x],
                                     [forward[1], -forward[0], y], [0.0, 0.0, 1.0]])
            texture_to_image = self.camera.homography @ tag_to_floor @ to_tag
            half = 0.5 * marker.side_m
            square = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
            outline = self._project(square @ tag_to_floor[:2, :2].T + (x, y))
            return [(texture, texture_to_image)], [outline]
        raise TypeError(f'unknown marker type {type(marker).__name__}')

    def render(self, pose: Sequence[float], marker: Marker, gain: float = 1.0,
               offset: float = 0.0) -> RenderedFrame:
        """
        Render the marker at floor pose ``(x, y, phi)`` (m, m, rad) with lighting applied.

        Each pixel is ``gain * radiance + offset + noise``, saturated to 0..255.
        """
        scene = self.render_scene([(pose, marker)], gain, offset)
        return RenderedFrame(scene.image, scene.truths[0])

    def render_scene(self, placements: Sequence[tuple[Sequence[float], Marker]],
                     gain: float = 1.0, offset: float = 0.0) -> SceneFrame:
        """
        Render several markers, each at its floor pose ``(x, y, phi)`` (m, m, rad), in one frame.

        Later placements are drawn over earlier ones where they overlap (flat markers at one
        height: no depth order). Lighting and noise as in :meth:`render`; one truth per
        placement, in their order (``visible`` ignores occlusion by another marker).
        """
        poses = [np.asarray(pose, dtype=float) for pose, _ in placements]
        for pose in poses:
            if pose.shape != (3,) or not np.all(np.isfinite(pose)):
                raise ValueError(f'pose must be finite (x, y, phi), got {pose!r}')
        noise = None
        if self._noise is not None:
            dy, dx = self._rng.integers(0, _NOISE_MARGIN_PX, 2)
            noise = self._noise[dy:dy + self.height, dx:dx + self.width]
        image = self._expose(self.background, gain, offset, noise)
        truths, windows = [], []
        # The blurred marker spreads one kernel radius beyond its outline, and blurring that
        # ring needs one more radius of floor around it.
        margin = 2 * self._blur_radius + 2
        for index, (pose, (_, marker)) in enumerate(zip(poses, placements)):
            try:
                layers, outlines = self._layers(pose, marker)
                centre = self.camera.project(pose[:2])
            except HomographyError:
                truths.append(RenderTruth(None, None, None, False))
                continue
            truths.append(self._truth(pose, centre, outlines))
            bounds = _bounds(_layer_corners(layers), margin, self.width, self.height)
            if bounds is not None:
                windows.append((bounds, [(index, layers)]))
        for bounds, drawn in _merge_overlapping(windows):
            layers = [layer for _, marker_layers in sorted(drawn, key=lambda item: item[0])
                      for layer in marker_layers]
            self._compose(image, bounds, layers, gain, offset, noise)
        return SceneFrame(image, tuple(truths))

    def _truth(self, pose: np.ndarray, centre: np.ndarray, outlines: list) -> RenderTruth:
        direction = self.camera.jacobian(centre) @ [np.cos(pose[2]), np.sin(pose[2])]
        centroid = np.mean([polygon_centroid(outline) for outline in outlines], axis=0)
        every = np.vstack(outlines)
        visible = bool(np.all(every >= -0.5) and np.all(every[:, 0] <= self.width - 0.5)
                       and np.all(every[:, 1] <= self.height - 0.5))
        return RenderTruth(centre, centroid, float(np.arctan2(direction[1], direction[0])),
                           visible)

    def _compose(self, image: np.ndarray, bounds: tuple[int, int, int, int], layers: list,
                 gain: float, offset: float, noise: np.ndarray | None) -> None:
        """Paint ``layers`` into the window ``bounds`` of the exposed ``image``, blurred."""
        margin = self._blur_radius
        x0, y0, x1, y1 = bounds
        scratch = self._sharp[y0:y1, x0:x1].copy()
        self._paint(scratch, [(first, _shift(second, x0, y0)) if _is_texture((first, second))
                              else (first - (x0, y0), second) for first, second in layers])
        blurred = self._blur(scratch)
        # Keep only the part whose blur saw all its neighbours (or the image border).
        left = x0 + (margin if x0 > 0 else 0)
        top = y0 + (margin if y0 > 0 else 0)
        right = x1 - (margin if x1 < self.width else 0)
        bottom = y1 - (margin if y1 < self.height else 0)
        if right > left and bottom > top:
            part = blurred[top - y0:bottom - y0, left - x0:right - x0]
            part_noise = None if noise is None else noise[top:bottom, left:right]
            image[top:bottom, left:right] = self._expose(part, gain, offset, part_noise)

    @staticmethod
    def _expose(radiance: np.ndarray, gain: float, offset: float,
                noise: np.ndarray | None) -> np.ndarray:
        if noise is not None:
            return cv2.addWeighted(radiance, gain, noise, 1.0, offset, dtype=cv2.CV_8U)
        if gain == 1.0 and offset == 0.0:
            return radiance.copy()
        return cv2.addWeighted(radiance, gain, radiance, 0.0, offset)


def _merge_overlapping(windows: list) -> list:
    """
    Merge windows ``((x0, y0, x1, y1), items)`` whose rectangles intersect, until none do.

    Each window is composed from the unblurred floor on its own: two that share pixels must
    be one, or the later would paint the floor over the earlier's marker.
    """
    pending, merged = list(windows), []
    while pending:
        bounds, items = pending.pop()
        index = next((index for index, (other, _) in enumerate(merged)
                      if bounds[0] < other[2] and other[0] < bounds[2]
                      and bounds[1] < other[3] and other[1] < bounds[3]), None)
        if index is None:
            merged.append((bounds, items))
            continue
        # The union may now reach a third window: it goes round again.
        other, other_items = merged.pop(index)
        union = (min(bounds[0], other[0]), min(bounds[1], other[1]),
                 max(bounds[2], other[2]), max(bounds[3], other[3]))
        pending.append((union, items + other_items))
    return merged


def _shift(texture_to_image: np.ndarray, x0: int, y0: int) -> np.ndarray:
    return np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ texture_to_image


def _inset(polygon: np.ndarray, distance: float) -> np.ndarray:
    """Move every edge of a convex polygon (N x 2) inwards by ``distance`` (miter joins)."""
    orientation = np.sign(np.sum(polygon[:, 0] * np.roll(polygon[:, 1], -1)
                                 - np.roll(polygon[:, 0], -1) * polygon[:, 1]))
    edges = np.roll(polygon, -1, axis=0) - polygon
    edges /= np.linalg.norm(edges, axis=1)[:, None]
    normals = orientation * np.column_stack([-edges[:, 1], edges[:, 0]])
    previous = np.roll(normals, 1, axis=0)
    cosine = np.sum(normals * previous, axis=1)
    return polygon + distance * (normals + previous) / (1.0 + cosine)[:, None]


def _is_texture(layer: tuple) -> bool:
    return isinstance(layer[1], np.ndarray)


def _layer_corners(layers: list) -> np.ndarray:
    return np.vstack([_texture_outline(*layer) if _is_texture(layer) else layer[0]
                      for layer in layers])


def _bounds(corners: np.ndarray, margin: int, width: int, height: int
            ) -> tuple[int, int, int, int] | None:
    """Integer window ``(x0, y0, x1, y1)`` around points (px) plus ``margin``, clipped."""
    x0 = max(int(np.floor(corners[:, 0].min())) - margin, 0)
    y0 = max(int(np.floor(corners[:, 1].min())) - margin, 0)
    x1 = min(int(np.ceil(corners[:, 0].max())) + margin + 1, width)
    y1 = min(int(np.ceil(corners[:, 1].max())) + margin + 1, height)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _texture_outline(texture: np.ndarray, texture_to_image: np.ndarray) -> np.ndarray:
    rows, cols = texture.shape[:2]
    corners = np.array([[-0.5, -0.5, 1.0], [cols - 0.5, -0.5, 1.0],
                        [cols - 0.5, rows - 0.5, 1.0], [-0.5, rows - 0.5, 1.0]])
    projected = corners @ texture_to_image.T
    return projected[:, :2] / projected[:, 2:]
