"""Reading one node's parameter from a ROS parameter file, resolved as rclpy resolves it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from visual_tracking.parameter_files import file_parameters


def node_parameter(path: str | Path, node_name: str, name: str, default: Any) -> Any:
    """
    Return the value the file ``path`` gives parameter ``name`` of node ``node_name``.

    ``node_name`` is fully qualified (``/controller_node``); the file is resolved for it as
    rclpy would (:mod:`visual_tracking.parameter_files`). ``default`` when the file gives the
    parameter no value.
    """
    value = file_parameters([path], node_name).get(name)
    return default if value is None else value
