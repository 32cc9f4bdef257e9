"""Declaring a node's parameters from one table: descriptors with types and ranges.

The nodes describe their parameters as ``name -> (default, description, range, read_only)``;
the type comes from the default (bool, float -> double, int, else string).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

__all__ = ["declare_parameters", "float_range", "integer_range", "parameter_descriptor"]


def parameter_descriptor(name: str, default: Any, description: str, value_range: Any,
                         read_only: bool) -> ParameterDescriptor:
    """The descriptor of one parameter; its type follows ``default``."""
    descriptor = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if isinstance(default, bool):
        descriptor.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, float):
        descriptor.type = ParameterType.PARAMETER_DOUBLE
        descriptor.floating_point_range = value_range or []
    elif isinstance(default, int):
        descriptor.type = ParameterType.PARAMETER_INTEGER
        descriptor.integer_range = value_range or []
    else:
        descriptor.type = ParameterType.PARAMETER_STRING
    return descriptor


def float_range(low: float, high: float) -> list[FloatingPointRange]:
    """A parameter descriptor's floating-point range [low, high]."""
    return [FloatingPointRange(from_value=low, to_value=high, step=0.0)]


def integer_range(low: int, high: int) -> list[IntegerRange]:
    """A parameter descriptor's integer range [low, high]."""
    return [IntegerRange(from_value=low, to_value=high, step=1)]


def declare_parameters(node: Node, parameters: Mapping[str, tuple[Any, str, Any, bool]]
                       ) -> dict[str, str]:
    """Declare ``name -> (default, description, range, read_only)`` parameters.

    A bad override (wrong type, out of range) falls back to the default; ``{name: reason}`` of
    each is returned so that the node reports them (and does not count them as set).
    """
    errors: dict[str, str] = {}
    for name, (default, description, value_range, read_only) in parameters.items():
        descriptor = parameter_descriptor(name, default, description, value_range, read_only)
        try:
            node.declare_parameter(name, default, descriptor)
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            errors[name] = str(error)
            node.declare_parameter(name, default, descriptor, ignore_override=True)
    return errors
