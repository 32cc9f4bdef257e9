"""Parameter services that answer every request: rclpy's, with nothing raised out of spin.

rclpy's :class:`rclpy.parameter_service.ParameterService` converts each incoming
``rcl_interfaces/Parameter`` with ``Parameter.from_parameter_msg``, which raises ValueError for a
ParameterValue type it does not know (e.g. 200) or TypeError for a value that does not match;
the exception leaves the service callback and ends the node's spin loop. Anything a node's own
parameter callbacks raise would do the same. And an empty parameter name passes rclpy's check
for undeclared parameters, so a request could declare a parameter "".
:class:`GuardedParameterService` answers such a request with an unsuccessful result that says
why, per parameter, and keeps the node up.

Use: ``Node(..., start_parameter_services=False)`` then ``GuardedParameterService(node)``.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService

__all__ = ["GuardedParameterService"]

_REASON_LIMIT = 300


def _failure(reason: str) -> SetParametersResult:
    if len(reason) > _REASON_LIMIT:
        reason = reason[:_REASON_LIMIT] + "..."
    return SetParametersResult(successful=False, reason=reason)


def _parameter(node: Any, message: Any) -> Parameter:
    """The rclpy Parameter of a message; ValueError names what is wrong.

    Undeclared names are refused here: rclpy 7.1's own check lets an empty name through (it
    tests ``any()`` of the undeclared names, and "" is falsy), which declares a parameter "".
    """
    if not node.has_parameter(message.name):
        raise ValueError(f"parameter '{message.name[:80]}' is not declared by this node")
    try:
        return Parameter.from_parameter_msg(message)
    except (ValueError, TypeError) as error:
        raise ValueError(
            f"parameter '{message.name[:80]}': invalid ParameterValue (type "
            f"{message.value.type}): {error}"
        ) from None


class GuardedParameterService(ParameterService):
    """rclpy's parameter services; a malformed request gets a reason, never an exception."""

    def _set_parameters_callback(self, request: Any, response: Any) -> Any:
        node = self._get_node()
        for message in request.parameters:
            try:
                result = node.set_parameters_atomically([_parameter(node, message)])
            except ValueError as error:
                result = _failure(str(error))
            except Exception as error:  # noqa: BLE001 - answer, never end the spin loop
                result = _failure(f"{type(error).__name__}: {error}")
                node.get_logger().error(f"set_parameters: {result.reason}")
            response.results.append(result)
        return response

    def _set_parameters_atomically_callback(self, request: Any, response: Any) -> Any:
        node = self._get_node()
        try:
            parameters = [_parameter(node, message) for message in request.parameters]
            response.result = node.set_parameters_atomically(parameters)
        except ValueError as error:
            response.result = _failure(str(error))
        except Exception as error:  # noqa: BLE001 - answer, never end the spin loop
            response.result = _failure(f"{type(error).__name__}: {error}")
            node.get_logger().error(f"set_parameters_atomically: {response.result.reason}")
        return response

    def _describe_parameters_callback(self, request: Any, response: Any) -> Any:
        return self._guarded(super()._describe_parameters_callback, request, response)

    def _get_parameters_callback(self, request: Any, response: Any) -> Any:
        return self._guarded(super()._get_parameters_callback, request, response)

    def _get_parameter_types_callback(self, request: Any, response: Any) -> Any:
        return self._guarded(super()._get_parameter_types_callback, request, response)

    def _list_parameters_callback(self, request: Any, response: Any) -> Any:
        return self._guarded(super()._list_parameters_callback, request, response)

    def _guarded(self, callback: Any, request: Any, response: Any) -> Any:
        try:
            return callback(request, response)
        except Exception as error:  # noqa: BLE001 - an empty answer, never an ended spin loop
            self._get_node().get_logger().error(
                f"parameter service: {type(error).__name__}: {str(error)[:_REASON_LIMIT]}"
            )
            return type(response)()
