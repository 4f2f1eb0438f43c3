"""
vt-colour: suggest HSV thresholds for a colour marker from a region of a photo.

The marker's pixels in the region ``--roi X Y W H`` (px) are separated from the grey floor
by Otsu's threshold on saturation. Hue is circular: the hues are rotated so that their
circular mean sits at 90 (OpenCV units, 0..179), percentiles are taken there and rotated
back, so a red marker gives ``hue_min > hue_max`` (wrap-around). The thresholds are the
``--percentile`` and ``100 - percentile`` values widened by ``--hue-margin`` and
``--sv-margin``. The mask of the whole image under these thresholds is written with
``--mask``. The thresholds are printed as camera_node parameters, ready to paste into a rig
file (``[hue, sat, val]`` triples; ``--rear`` names the rear patch of a two-colour marker)::

    camera_node:
      ros__parameters:
        hsv_min: [170, 120, 60]
        hsv_max: [8, 255, 255]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys

import cv2
import numpy as np

from visual_tracking.vision.hsv import HsvRange, HsvThreshold
import yaml

#: Otsu split only counts when the two saturation classes differ by this much (0..255).
_MIN_SATURATION_CONTRAST = 40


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


def camera_parameters(hsv_range: HsvRange, rear: bool = False) -> dict:
    """Return ``{'camera_node': {'ros__parameters': {hsv_min, hsv_max}}}`` for ``hsv_range``."""
    prefix = 'rear_' if rear else ''
    return {'camera_node': {'ros__parameters': {
        f'{prefix}hsv_min': [hsv_range.hue_min, hsv_range.sat_min, hsv_range.val_min],
        f'{prefix}hsv_max': [hsv_range.hue_max, hsv_range.sat_max, hsv_range.val_max]}}}


def main(argv: Sequence[str] | None = None) -> int:
    """Print suggested thresholds; 0 on success, 2 on bad input."""
    parser = argparse.ArgumentParser(prog='vt-colour', description=__doc__.split('\n')[0])
    parser.add_argument('image', help='photo (any format OpenCV reads)')
    parser.add_argument('--roi', nargs=4, type=int, required=True, metavar=('X', 'Y', 'W', 'H'),
                        help='region around the marker (px)')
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
    image = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if image is None:
        print(f'vt-colour: error: cannot read image {args.image}', file=sys.stderr)
        return 2
    x, y, width, height = args.roi
    if width <= 0 or height <= 0 or x < 0 or y < 0 or x + width > image.shape[1] \
            or y + height > image.shape[0]:
        print(f'vt-colour: error: roi {args.roi} is not inside the '
              f'{image.shape[1]} x {image.shape[0]} image', file=sys.stderr)
        return 2
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    hsv_range = suggest_range(marker_pixels(hsv[y:y + height, x:x + width]), args.percentile,
                              args.hue_margin, args.sv_margin)
    mask = HsvThreshold(hsv_range)(hsv, np.empty(hsv.shape[:2], np.uint8))
    inside = int(np.count_nonzero(mask[y:y + height, x:x + width]))
    outside = int(np.count_nonzero(mask)) - inside
    print(yaml.safe_dump(camera_parameters(hsv_range, args.rear), sort_keys=False,
                         default_flow_style=None), end='')
    print(f'# mask: {inside} px inside the roi, {outside} px outside it')
    if args.mask and not cv2.imwrite(args.mask, mask):
        print(f'vt-colour: error: cannot write {args.mask}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
