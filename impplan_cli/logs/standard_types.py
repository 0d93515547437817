"""The standard definitions of the message types the fast path reads, as field signatures.

The fast path reads a topic only when the definition its decoder would use is the standard
one (:func:`impplan_cli.signals.fastpath.layout_for`). Comparing against rosbags' type stores
would import a distribution's store (about 0.1 s, several hundred generated classes) on
every run, so the standard definitions are spelt out here, in the form of
:func:`signature`; a test checks them against rosbags' stores of every distribution.

A signature lists a type's fields in order, nested message types expanded: ``(name,
node)`` with node ``("base", (type, string bound))``, ``("msg", type name, fields)``, or
``(nodetype, element, count)`` for arrays (nodetype 3, fixed count) and sequences (4, 0).
Nested types are named as rosbags names them (``std_msgs/msg/Header``): a schema whose
types are the standard ones under the standard names cannot conflict with a distribution's
store when registered into it, which is what the library path does with it.
"""

from __future__ import annotations

from typing import Any

from impplan_cli.logs.fast.layout import (
    FLOAT64_ARRAY,
    ODOMETRY,
    POSE_STAMPED,
    STRING,
    TWIST_STAMPED,
)

Signature = tuple[Any, ...]

_ARRAY, _SEQUENCE = 3, 4  # rosbags' Nodetype values


def _base(name: str) -> tuple[str, tuple[str, int]]:
    return ("base", (name, 0))


def _msg(name: str, *fields: tuple[str, Any]) -> tuple[str, str, Signature]:
    return ("msg", name, fields)


_F64, _U32 = _base("float64"), _base("uint32")
_TEXT = _base("string")
_TIME = _msg("builtin_interfaces/msg/Time", ("sec", _base("int32")), ("nanosec", _U32))
_POINT = _msg("geometry_msgs/msg/Point", ("x", _F64), ("y", _F64), ("z", _F64))
_VECTOR3 = _msg("geometry_msgs/msg/Vector3", ("x", _F64), ("y", _F64), ("z", _F64))
_QUATERNION = _msg("geometry_msgs/msg/Quaternion", *((c, _F64) for c in "xyzw"))
_POSE = _msg("geometry_msgs/msg/Pose", ("position", _POINT), ("orientation", _QUATERNION))
_TWIST = _msg("geometry_msgs/msg/Twist", ("linear", _VECTOR3), ("angular", _VECTOR3))
_COVARIANCE = (_ARRAY, _F64, 36)


def _body(header: tuple[str, str, Signature]) -> dict[str, Signature]:
    return {
        POSE_STAMPED: (("header", header), ("pose", _POSE)),
        TWIST_STAMPED: (("header", header), ("twist", _TWIST)),
        ODOMETRY: (
            ("header", header),
            ("child_frame_id", _TEXT),
            (
                "pose",
                _msg(
                    "geometry_msgs/msg/PoseWithCovariance",
                    ("pose", _POSE),
                    ("covariance", _COVARIANCE),
                ),
            ),
            (
                "twist",
                _msg(
                    "geometry_msgs/msg/TwistWithCovariance",
                    ("twist", _TWIST),
                    ("covariance", _COVARIANCE),
                ),
            ),
        ),
        FLOAT64_ARRAY: (
            (
                "layout",
                _msg(
                    "std_msgs/msg/MultiArrayLayout",
                    (
                        "dim",
                        (
                            _SEQUENCE,
                            _msg(
                                "std_msgs/msg/MultiArrayDimension",
                                ("label", _TEXT),
                                ("size", _U32),
                                ("stride", _U32),
                            ),
                            0,
                        ),
                    ),
                    ("data_offset", _U32),
                ),
            ),
            ("data", (_SEQUENCE, _F64, 0)),
        ),
        STRING: (("data", _TEXT),),
    }


STANDARD: dict[str, dict[str, Signature]] = {
    "cdr": _body(_msg("std_msgs/msg/Header", ("stamp", _TIME), ("frame_id", _TEXT))),
    "ros1": _body(
        _msg("std_msgs/msg/Header", ("seq", _U32), ("stamp", _TIME), ("frame_id", _TEXT))
    ),
}
"""Per encoding (ROS 2 ``cdr``, ``ros1``), each type's standard signature (ROS 1's header
has a sequence number; rosbags reads its ``time`` as ``builtin_interfaces/msg/Time``)."""


def signature(lookup: Any, msgtype: str, depth: int = 0, seen: set[str] | None = None) -> Signature:
    """The fields of ``msgtype`` in the type table ``lookup`` (rosbags' ``fielddefs``
    form), nested message types expanded (their names, field names and base types).
    ``seen``, when given, collects the names of the nested types."""
    if depth > 8:
        raise ValueError("nested too deep")
    _, fields = lookup[msgtype]
    out = []
    for name, (nodetype, detail) in fields:
        out.append((name, _node(lookup, int(nodetype), detail, depth, seen)))
    return tuple(out)


def _node(lookup: Any, nodetype: int, detail: Any, depth: int, seen: set[str] | None) -> Any:
    if nodetype == 1:  # base: (type, string bound)
        return ("base", tuple(detail))
    if nodetype == 2:  # message
        if seen is not None:
            seen.add(str(detail))
        return ("msg", str(detail), signature(lookup, str(detail), depth + 1, seen))
    inner, count = detail  # array or sequence of an element
    return (nodetype, _node(lookup, int(inner[0]), inner[1], depth, seen), int(count))
