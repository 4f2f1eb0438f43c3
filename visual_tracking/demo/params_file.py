"""Reading one node's parameter from a ROS parameter file, resolved as rclpy resolves it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from visual_tracking.nodes.unknown_parameters import PARAMETERS_KEY, section_matches
import yaml


def node_parameter(path: str | Path, node_name: str, name: str, default: Any) -> Any:
    """
    Return the value the file ``path`` gives parameter ``name`` of node ``node_name``.

    ``node_name`` is fully qualified (``/controller_node``). Every top-level section that
    applies to the node counts, wildcards (``/**:``) included, and a later section overrides
    an earlier one, as rclpy merges them; ``default`` when no section gives the parameter.
    """
    with open(path, encoding='utf-8') as stream:
        document = yaml.safe_load(stream) or {}
    value = default
    for section, content in document.items():
        parameters = content.get(PARAMETERS_KEY) if isinstance(content, dict) else None
        if (isinstance(parameters, dict) and name in parameters
                and section_matches(str(section), node_name)):
            value = parameters[name]
    return value
