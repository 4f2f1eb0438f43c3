"""
vt-colour: suggest HSV thresholds for a colour marker, picked by a pixel or a region of a photo.

The marker is picked in one of two ways:

* ``--at U,V`` (px, column and row, as an image viewer shows them): the pixels connected to
  that one (8-neighbours) whose colour is within ``--tolerance`` of its colour, hue within
  +-10, saturation and value within +-60 by default (OpenCV units: hue 0..179, the others
  0..255). A flood fill over the photo in HSV, compared with the picked pixel, not with the
  neighbour: a gradual shading cannot lead it onto the floor. Hue is circular: a red marker's
  hues on both sides of 0 are one interval. The grey floor differs in saturation, so the
  fill stops at the marker's rim. Pick a pixel inside the marker, away from a highlight.
* ``--roi X Y W H`` (px): the region's marker pixels are separated from the grey floor by
  Otsu's threshold on saturation.

Hue is circular: the hues are rotated so that their circular mean sits at 90, percentiles
are taken there and rotated back, so a red marker gives ``hue_min > hue_max``
(wrap-around). The thresholds are the ``--percentile`` and ``100 - percentile`` values
widened by ``--hue-margin`` and ``--sv-margin``. The mask of the whole image under these
thresholds is written with ``--mask``. The thresholds are printed as camera_node
parameters, ready to paste into a rig file (``[hue, sat, val]`` triples; ``--rear`` names
the rear patch of a two-colour marker; ``--robot N`` the robot ``N`` of camera_node's
``robots``, as ``N.hsv_min``)::

    camera_node:
      ros__parameters:
        r1.hsv_min: [170, 120, 60]
        r1.hsv_max: [8, 255, 255]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys

import cv2
import numpy as np

from visual_tracking.vision.hsv import HsvRange, HsvThreshold
import yaml

#: Otsu split only counts when the two saturation classes differ by this much (0..255);
#: a picked pixel less saturated than this is the floor, not a colour marker.
_MIN_SATURATION_CONTRAST = 40
#: ``--at``'s default tolerance about the picked pixel: hue, saturation, value.
FILL_TOLERANCE = (10, 60, 60)


def marker_pixels(hsv_region: np.ndarray) -> np.ndarray:
    """HSV pixels (N x 3) of the coloured marker in a region that also shows the floor."""
    pixels = hsv_region.reshape(-1, 3)
    saturation = pixels[:, 1].reshape(-1, 1)
    split, _ = cv2.threshold(saturation, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    high = pixels[:, 1] > split
    if high.all() or not high.any():
        return pixels
    if pixels[high, 1].mean() - pixels[~high, 1].mean() < _MIN_SATURATION_CONTRAST:
        return pixels  # One population only: the region is all marker (or all floor).
    return pixels[high]


def picked_marker(hsv: np.ndarray, seed: tuple[int, int],
                  tolerance: Sequence[int] = FILL_TOLERANCE) -> np.ndarray:
    """
    Mask (bool, image shape) of the marker at pixel ``seed`` ``(u, v)``: a flood fill in HSV.

    8-connected pixels within ``tolerance`` (hue, saturation, value) of the seed's own
    colour; the hues are turned so that the seed's sits at 90, so a fill wraps through red.
    """
    u, v = seed
    turned = hsv.copy()
    turned[..., 0] = (hsv[..., 0].astype(int) - int(hsv[v, u, 0]) + 90) % 180
    mask = np.zeros((hsv.shape[0] + 2, hsv.shape[1] + 2), np.uint8)
    limits = tuple(float(value) for value in tolerance)
    cv2.floodFill(turned, mask, (u, v), (0, 0, 0), limits, limits,
                  8 | cv2.FLOODFILL_FIXED_RANGE | cv2.FLOODFILL_MASK_ONLY | (255 << 8))
    return mask[1:-1, 1:-1] > 0


def suggest_range(pixels: np.ndarray, percentile: float = 2.0, hue_margin: int = 4,
                  sv_margin: int = 30) -> HsvRange:
    """Thresholds covering the central ``100 - 2 percentile`` % of the marker pixels, widened."""
    hue = pixels[:, 0].astype(float)
    angle = hue * (2.0 * np.pi / 180.0)
    mean = np.arctan2(np.sin(angle).mean(), np.cos(angle).mean()) * 180.0 / (2.0 * np.pi)
    rotated = (hue - mean + 90.0) % 180.0
    low, high = np.percentile(rotated, [percentile, 100.0 - percentile])
    low, high = low - hue_margin, high + hue_margin
    if high - low >= 179.0:
        hue_min, hue_max = 0, 179
    else:
        hue_min = int(np.floor(low + mean - 90.0)) % 180
        hue_max = int(np.ceil(high + mean - 90.0)) % 180
    bounds = []
    for channel in (1, 2):
        low, high = np.percentile(pixels[:, channel], [percentile, 100.0 - percentile])
        bounds += [int(max(low - sv_margin, 0)), int(min(high + sv_margin, 255))]
    return HsvRange(hue_min, hue_max, *bounds)


def camera_parameters(hsv_range: HsvRange, rear: bool = False, robot: str = '') -> dict:
    """Return ``{'camera_node': {'ros__parameters': {[N.][rear_]hsv_min, ...max}}}``."""
    prefix = (f'{robot}.' if robot else '') + ('rear_' if rear else '')
    return {'camera_node': {'ros__parameters': {
        f'{prefix}hsv_min': [hsv_range.hue_min, hsv_range.sat_min, hsv_range.val_min],
        f'{prefix}hsv_max': [hsv_range.hue_max, hsv_range.sat_max, hsv_range.val_max]}}}


def _pixel(text: str) -> tuple[int, int]:
    """Parse ``--at U,V`` (px)."""
    try:
        u, v = (int(value) for value in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'expected U,V in px (e.g. 320,240), got {text!r}') from None
    return u, v


def main(argv: Sequence[str] | None = None) -> int:
    """Print suggested thresholds; 0 on success, 2 on bad input."""
    parser = argparse.ArgumentParser(prog='vt-colour',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('image', help='photo (any format OpenCV reads)')
    pick = parser.add_mutually_exclusive_group(required=True)
    pick.add_argument('--at', type=_pixel, metavar='U,V',
                      help='a pixel inside the marker (px): flood fill from it')
    pick.add_argument('--roi', nargs=4, type=int, metavar=('X', 'Y', 'W', 'H'),
                      help='region around the marker (px)')
    parser.add_argument('--tolerance', nargs=3, type=int, default=list(FILL_TOLERANCE),
                        metavar=('H', 'S', 'V'),
                        help="--at: each channel's largest difference from the picked pixel "
                             '(default %(default)s)')
    parser.add_argument('--robot', metavar='NAME', default='',
                        help="print NAME.hsv_min/max, for robot NAME of camera_node's robots")
    parser.add_argument('--mask', metavar='OUT.png', help='write the thresholded mask')
    parser.add_argument('--percentile', type=float, default=2.0,
                        help='tail (%%) cut from each side of every channel (default 2)')
    parser.add_argument('--hue-margin', type=int, default=4, help='hue margin (0..179 units)')
    parser.add_argument('--sv-margin', type=int, default=30, help='saturation/value margin')
    parser.add_argument('--rear', action='store_true',
                        help='the rear patch of a two_colour marker: print rear_hsv_min/max')
    args = parser.parse_args(argv)
    if not 0.0 <= args.percentile < 50.0:
        parser.error('--percentile must be in [0, 50)')
    if any(value < 0 for value in args.tolerance):
        parser.error('--tolerance values must be >= 0')
    image = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if image is None:
        print(f'vt-colour: error: cannot read image {args.image}', file=sys.stderr)
        return 2
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    height, width = hsv.shape[:2]
    if args.at is not None:
        u, v = args.at
        if not (0 <= u < width and 0 <= v < height):
            print(f'vt-colour: error: pixel {u},{v} is not inside the {width} x {height} '
                  'image', file=sys.stderr)
            return 2
        if hsv[v, u, 1] < _MIN_SATURATION_CONTRAST:
            print(f'vt-colour: error: pixel {u},{v} is grey (saturation {hsv[v, u, 1]} of '
                  '255), not a colour marker: pick a pixel inside the marker', file=sys.stderr)
            return 2
        region = picked_marker(hsv, (u, v), args.tolerance)
        pixels, where = hsv[region], f'the {np.count_nonzero(region)} px picked at {u},{v}'
    else:
        x, y, w, h = args.roi
        if w <= 0 or h <= 0 or x < 0 or y < 0 or x + w > width or y + h > height:
            print(f'vt-colour: error: roi {args.roi} is not inside the '
                  f'{width} x {height} image', file=sys.stderr)
            return 2
        region = np.zeros((height, width), bool)
        region[y:y + h, x:x + w] = True
        pixels, where = marker_pixels(hsv[y:y + h, x:x + w]), 'the roi'
    hsv_range = suggest_range(pixels, args.percentile, args.hue_margin, args.sv_margin)
    mask = HsvThreshold(hsv_range)(hsv, np.empty(hsv.shape[:2], np.uint8))
    inside = int(np.count_nonzero(mask[region]))
    outside = int(np.count_nonzero(mask)) - inside
    print(yaml.safe_dump(camera_parameters(hsv_range, args.rear, args.robot), sort_keys=False,
                         default_flow_style=None), end='')
    print(f'# mask: {inside} px inside {where}, {outside} px outside it')
    if args.mask and not cv2.imwrite(args.mask, mask):
        print(f'vt-colour: error: cannot write {args.mask}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
