"""
Packing BGR arrays into ``sensor_msgs/Image``, apart from the other messages.

Apart because it needs OpenCV (through the image conversion): a node that sends no image
(trajectory_node, controller_node) then does not load it.
"""

from __future__ import annotations

import array

from builtin_interfaces.msg import Time
import numpy as np
from sensor_msgs.msg import Image

from visual_tracking.vision.image_conversion import bgr_to_image_fields


def image_message(bgr: np.ndarray, stamp: Time, frame_id: str) -> Image:
    """
    Pack a BGR array into a stamped ``bgr8`` ``sensor_msgs/Image``.

    The pixels go in as an ``array.array``: given ``bytes``, the generated setter checks every
    byte in Python, about 7 ms for a 640x480 frame.
    """
    fields = bgr_to_image_fields(bgr)
    fields['data'] = array.array('B', fields['data'])
    message = Image(**fields)
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    return message
