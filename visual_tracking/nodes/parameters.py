"""
Declaring and validating node parameters the ros2/demos way, from one table per node.

Each node lists :class:`ParameterSpec` entries; :func:`declare` turns them into declared
parameters with a ``ParameterDescriptor`` (description, range, read-only) and registers a
validation callback that rejects, with a reason, values that are non-finite, out of range,
of the wrong length, or refused by the spec's own check.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Optional, Sequence

import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter: name, default (its type fixes the parameter type), and its rules.

    ``minimum``/``maximum`` bound a number, or every element of a number array;
    ``length`` fixes an array's length; ``check`` returns a reason to refuse a value, or None.
    """

    name: str
    default: Any
    description: str
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    read_only: bool = False
    length: Optional[int] = None
    check: Optional[Callable[[Any], Optional[str]]] = None

    def descriptor(self) -> ParameterDescriptor:
        """Build the descriptor shown by ``ros2 param describe``."""
        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only)
        constraints = []
        if self.length is not None:
            constraints.append(f'exactly {self.length} values')
        if isinstance(self.default, bool) or not isinstance(self.default, (int, float)):
            if self.minimum is not None or self.maximum is not None:
                constraints.append(f'each value in [{self.minimum}, {self.maximum}]')
        elif isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.minimum if self.minimum is not None else -2 ** 62),
                to_value=int(self.maximum if self.maximum is not None else 2 ** 62), step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.minimum if self.minimum is not None else -math.inf),
                to_value=float(self.maximum if self.maximum is not None else math.inf),
                step=0.0)]
        descriptor.additional_constraints = '; '.join(constraints)
        return descriptor

    def reason_to_refuse(self, value: Any) -> Optional[str]:
        """Why ``value`` is not acceptable, or None."""
        numbers = value if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else None
        if numbers is not None:
            numbers = list(numbers)
            if self.length is not None and len(numbers) != self.length:
                return f'{self.name} needs {self.length} values, got {len(numbers)}'
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            numbers = [value]
        for number in numbers or ():
            if isinstance(number, (int, float)) and not isinstance(number, bool):
                if not math.isfinite(number):
                    return f'{self.name} must be finite, got {number}'
                if self.minimum is not None and number < self.minimum:
                    return f'{self.name} must be >= {self.minimum}, got {number}'
                if self.maximum is not None and number > self.maximum:
                    return f'{self.name} must be <= {self.maximum}, got {number}'
        return self.check(value) if self.check is not None else None


def check_homography(values: Sequence[float]) -> Optional[str]:
    """Refuse a row-major 3x3 homography that is singular or not finite."""
    try:
        GroundPlaneCamera(np.reshape(values, (3, 3)))
    except (HomographyError, ValueError) as error:
        return f'homography: {error}'
    return None


def declare(node: Node, specs: Sequence[ParameterSpec],
            apply: Optional[Callable[[dict], None]] = None) -> dict:
    """
    Declare ``specs`` on ``node`` and return their current values by name.

    Values loaded from a parameter file are checked like runtime changes: a bad one raises
    ``ValueError`` naming the parameter, so a node never starts misconfigured. Later changes
    go through the same checks (refused with a reason) and, once accepted, are handed to
    ``apply`` as a ``{name: value}`` mapping.
    """
    by_name = {spec.name: spec for spec in specs}
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    values = {spec.name: node.get_parameter(spec.name).value for spec in specs}
    for spec in specs:
        reason = spec.reason_to_refuse(values[spec.name])
        if reason is not None:
            raise ValueError(f'parameter {reason}')

    def validate(parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            reason = spec.reason_to_refuse(parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(validate)
    if apply is not None:
        def post_set(parameters: list[Parameter]) -> None:
            changed = {p.name: p.value for p in parameters if p.name in by_name}
            if changed:
                apply(changed)
        node.add_post_set_parameters_callback(post_set)
    return values
