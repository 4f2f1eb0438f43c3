"""
Tunable settings declared once: default, unit, range and description on a dataclass field.

The core's configuration dataclasses (:class:`~visual_tracking.core.controller.ControllerConfig`,
:class:`~visual_tracking.core.supervisor.SafetyConfig`,
:class:`~visual_tracking.core.limits.CommandLimits`,
:class:`~visual_tracking.core.rejoin.RejoinConfig`) declare each field with :func:`setting`.
The ROS parameters of the nodes and the keys of scenario files are generated from these
fields, so a quantity has one name, one default and one range everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, Field, field, fields, replace
import math
from typing import Any, Mapping, Optional, Sequence, TypeVar

Config = TypeVar('Config')


def one_of(value: Any, choices: Sequence[str]) -> Optional[str]:
    """Say why ``value`` is none of ``choices`` (the empty text shown as ``''``), or None."""
    if value in choices:
        return None
    names = ', '.join(choice if choice else "''" for choice in choices)
    return f'must be one of {names}, got {value!r}'


@dataclass(frozen=True)
class Setting:
    """
    What a field means: description, unit, bounds (every element of a tuple), choices.

    ``any_length``: a tuple of any length is accepted (its user checks it), the default's
    length is only an example.
    """

    description: str
    unit: str = ''
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    choices: Optional[tuple[str, ...]] = None
    read_only: bool = False
    any_length: bool = False

    def text(self) -> str:
        """Return the description with its unit, as shown to users."""
        return f'{self.description} ({self.unit})' if self.unit else self.description

    def reason_to_refuse(self, value: Any, default: Any) -> Optional[str]:
        """
        Say why ``value`` cannot be this setting, or None: the one message of each rule.

        The default fixes the type: a bool, an integer, a number, a string, or a sequence of
        numbers of the default's length (of any length with ``any_length``). Numbers must be
        finite and within the bounds.
        """
        if isinstance(default, (tuple, list)):
            if not (isinstance(value, (list, tuple)) or hasattr(value, 'tolist')):
                return f'must be a list of numbers, got {value!r}'
            numbers = list(value)
            if not self.any_length and len(numbers) != len(default):
                return f'must be a list of {len(default)} numbers, got {value!r}'
        elif isinstance(default, bool):
            return None if isinstance(value, bool) else f'must be true or false, got {value!r}'
        elif isinstance(default, str):
            if not isinstance(value, str):
                return f'must be a text, got {value!r}'
            return None if self.choices is None else one_of(value, self.choices)
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                return f'must be an integer, got {value!r}'
            numbers = [value]
        else:
            numbers = [value]
        for number in numbers:
            if isinstance(number, bool) or not isinstance(number, (int, float)):
                return f'must be a number, got {number!r}'
            if not math.isfinite(number):
                return f'must be finite, got {number!r}'
            if self.minimum is not None and number < self.minimum:
                return f'must be >= {self.minimum}, got {number!r}'
            if self.maximum is not None and number > self.maximum:
                return f'must be <= {self.maximum}, got {number!r}'
        return None


def setting(default: Any, description: str, unit: str = '', minimum: Optional[float] = None,
            maximum: Optional[float] = None, choices: Optional[tuple[str, ...]] = None,
            read_only: bool = False, any_length: bool = False) -> Any:
    """Declare a dataclass field with its :class:`Setting` (``read_only``: fixed in a node)."""
    return field(default=default, metadata={'setting': Setting(
        description, unit, minimum, maximum, choices, read_only, any_length)})


def settings_of(config_class: type) -> list[tuple[Field, Setting]]:
    """List the fields of ``config_class`` declared with :func:`setting`, in order."""
    return [(item, item.metadata['setting']) for item in fields(config_class)
            if 'setting' in item.metadata]


def with_settings(defaults: Config, values: Mapping[str, Any]) -> Config:
    """
    Return ``defaults`` with the settings in ``values`` (by field name) replaced.

    Values are converted to the field's type (lists to tuples of the default's element
    types, integers to floats where the field is a float); check them first with
    :meth:`Setting.reason_to_refuse`.
    """
    converted = {}
    for item, _ in settings_of(type(defaults)):
        if item.name not in values:
            continue
        value, default = values[item.name], getattr(defaults, item.name)
        if isinstance(default, tuple):
            kind = type(default[0]) if default else float
            value = tuple(kind(number) for number in value)
        elif isinstance(default, float):
            value = float(value)
        converted[item.name] = value
    return replace(defaults, **converted)


def settings_from(defaults: Config, values: Mapping[str, Any], prefix: str = '') -> Config:
    """Return ``defaults`` with the settings that ``values`` (parameters by name) give."""
    names = {item.name for item, _ in settings_of(type(defaults))}
    return with_settings(defaults, {name: values[prefix + name] for name in names
                                    if prefix + name in values})


def refused_settings(defaults: Config, values: Mapping[str, Any], prefix: str = '') -> list[str]:
    """Why each setting of ``defaults`` given in ``values`` (by name) cannot be: a line each."""
    lines = []
    for item, rule in settings_of(type(defaults)):
        name = prefix + item.name
        if name in values:
            reason = rule.reason_to_refuse(values[name], getattr(defaults, item.name))
            if reason is not None:
                lines.append(f'{name} {reason}')
    return lines
