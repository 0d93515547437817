"""Write logs in every format impplan reads, with the real writers.

rosbags' writers produce ROS 1 bags and ROS 2 bags (sqlite3 and mcap storage);
the mcap library produces bare MCAP files (ros2 profile with CDR, ros1 profile,
or JSON channels). Messages are built and serialised with a rosbags type store,
so the same message objects go into every format.

Example:
    >>> with LogWriter(path, LogFormat.MCAP) as log:          # doctest: +SKIP
    ...     pose = log.add_topic("/odom", "nav_msgs/msg/Odometry")
    ...     log.write(pose, t_ns, log.odometry(t_ns, "odom", "base", p, q, v, w))
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from impplan_cli.errors import ConfigError
from impplan_cli.logs.formats import LogFormat

McapProfile = Literal["ros2", "ros1", "json"]
Compression = Literal["none", "bz2", "lz4", "zstd"]


class LogWriter:
    """Write a log in one of :class:`LogFormat`'s formats.

    Args:
        path: The output path; a ROS 2 bag is a directory. It must not exist.
        fmt: The container format.
        mcap_profile: For bare MCAP: ``ros2`` (CDR), ``ros1`` (ros1msg) or ``json``.
        compression: Chunk compression: ROS 1 ``none|bz2|lz4``; MCAP ``none|lz4|zstd``;
            ROS 2 bags are written uncompressed.
        chunk_bytes: Uncompressed bytes per chunk of ROS 1 bags and MCAP files (the writers'
            default, 1 MiB, when None): small chunks lose less of a log cut short.
    """

    def __init__(
        self,
        path: str | Path,
        fmt: LogFormat,
        *,
        mcap_profile: McapProfile = "ros2",
        compression: Compression | None = None,
        chunk_bytes: int | None = None,
    ) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        self.format = fmt
        self.mcap_profile: McapProfile = mcap_profile if fmt is LogFormat.MCAP else "ros2"
        if fmt is LogFormat.ROS1:
            self.mcap_profile = "ros1"
        self.ros_version = 1 if self.mcap_profile == "ros1" else 2
        store = Stores.ROS1_NOETIC if self.ros_version == 1 else Stores.ROS2_HUMBLE
        self.typestore: Any = get_typestore(store)
        self.compression = compression
        self.chunk_bytes = chunk_bytes
        self._writer: Any = None
        self._handles: list[tuple[Any, str]] = []
        self._stream: Any = None

    # -- container -------------------------------------------------------------------------

    def __enter__(self) -> LogWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def open(self) -> None:
        """Create the output."""
        fmt = self.format
        if fmt is LogFormat.MCAP:
            from mcap.writer import CompressionType

            from impplan_cli.logs.mcap_bulk import BulkWriter as Writer

            mode = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4}.get(
                self.compression or "zstd", CompressionType.ZSTD
            )
            self._stream = self.path.open("xb")
            size = 1 << 20 if self.chunk_bytes is None else self.chunk_bytes
            self._writer = Writer(self._stream, compression=mode, chunk_size=size)
            self._writer.start(
                profile="" if self.mcap_profile == "json" else self.mcap_profile, library="impplan"
            )
        elif fmt is LogFormat.ROS1:
            from rosbags.rosbag1 import Writer as Writer1

            self._writer = Writer1(self.path)
            if self.compression in {"bz2", "lz4"}:
                self._writer.set_compression(Writer1.CompressionFormat[self.compression.upper()])
            if self.chunk_bytes is not None:
                self._writer.chunk_threshold = self.chunk_bytes
            self._writer.open()
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            plugin = StoragePlugin.MCAP if fmt is LogFormat.ROS2_MCAP else StoragePlugin.SQLITE3
            self._writer = Writer2(self.path, version=9, storage_plugin=plugin)
            self._writer.open()

    def close(self) -> None:
        """Finish the output (indexes, summary, metadata)."""
        if self._writer is None:
            return
        if self.format is LogFormat.MCAP:
            self._writer.finish()
            self._stream.close()
        else:
            self._writer.close()
        self._writer = None

    def add_topic(self, topic: str, msgtype: str) -> int:
        """Register ``topic`` of ROS type ``msgtype``; returns a handle for :meth:`write`."""
        msgtype = normalize_msgtype(msgtype)
        if msgtype not in self.typestore.types:
            raise ConfigError("unknown message type", value=msgtype, hint="use a standard ROS type")
        if self.format is LogFormat.MCAP:
            if self.mcap_profile == "json":
                schema = self._writer.register_schema(msgtype, "jsonschema", b"{}")
                channel = self._writer.register_channel(topic, "json", schema)
            else:
                text, _ = self.typestore.generate_msgdef(msgtype, ros_version=self.ros_version)
                encoding = "ros1msg" if self.ros_version == 1 else "ros2msg"
                schema = self._writer.register_schema(
                    ros_name(msgtype) if self.ros_version == 1 else msgtype.replace("/msg/", "/"),
                    encoding,
                    text.encode(),
                )
                channel = self._writer.register_channel(
                    topic, "ros1" if self.ros_version == 1 else "cdr", schema
                )
            self._handles.append((channel, msgtype))
        else:
            conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._handles.append((conn, msgtype))
        return len(self._handles) - 1

    def serialize(self, handle: int, msg: object) -> bytes:
        """The bytes of ``msg`` in the encoding of ``handle``'s topic."""
        _, msgtype = self._handles[handle]
        if self.mcap_profile == "json":
            return json.dumps(to_plain(msg)).encode()
        if self.ros_version == 1:
            return bytes(self.typestore.serialize_ros1(msg, msgtype))
        return bytes(self.typestore.serialize_cdr(msg, msgtype))

    def write(self, handle: int, t_ns: int, msg: object) -> None:
        """Write ``msg`` on ``handle``'s topic at log time ``t_ns`` (integer nanoseconds)."""
        self.write_raw(handle, t_ns, self.serialize(handle, msg))

    def write_raw(self, handle: int, t_ns: int, data: bytes) -> None:
        """Write pre-serialised bytes (in the topic's encoding) at log time ``t_ns``."""
        target, _ = self._handles[handle]
        if self.format is LogFormat.MCAP:
            self._writer.add_message(target, log_time=t_ns, data=data, publish_time=t_ns)
        else:
            self._writer.write(target, t_ns, data)

    def write_fixed(self, handle: int, t_ns: NDArray[np.int64], data: NDArray[np.uint8]) -> None:
        """Write ``len(t_ns)`` pre-serialised messages of one size (``data``: (N, size)
        bytes) at log times ``t_ns``; MCAP lays out a whole chunk at once, the bags take
        them one by one. A topic written this way is not also written with :meth:`write_raw`.
        """
        target, _ = self._handles[handle]
        if self.format is LogFormat.MCAP:
            self._writer.add_fixed(target, t_ns, data)
            return
        for t, row in zip(t_ns.tolist(), data, strict=True):
            self._writer.write(target, t, row.tobytes())

    def add_metadata(self, name: str, data: dict[str, str]) -> bool:
        """Store key-value metadata: an MCAP metadata record, or ROS 2 bag ``custom_data``.

        Returns False for ROS 1 bags, which have no place for it (write a topic instead).
        """
        if self.format is LogFormat.MCAP:
            self._writer.add_metadata(name, data)
            return True
        if self.format is LogFormat.ROS1:
            return False
        for key, value in data.items():
            self._writer.set_custom_data(f"{name}.{key}", value)
        return True

    # -- messages --------------------------------------------------------------------------

    def msg(self, msgtype: str, **fields: Any) -> Any:
        """Build a message of ``msgtype`` from its fields."""
        return self.typestore.types[normalize_msgtype(msgtype)](**fields)

    def stamp(self, t_ns: int) -> Any:
        """A ``builtin_interfaces/Time`` (ROS 2) or ``time`` (ROS 1) for ``t_ns``."""
        sec, nanosec = divmod(int(t_ns), 1_000_000_000)
        return self.msg("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)

    def header(self, t_ns: int, frame_id: str, seq: int = 0) -> Any:
        """A ``std_msgs/Header`` stamped ``t_ns``."""
        fields: dict[str, Any] = {"stamp": self.stamp(t_ns), "frame_id": frame_id}
        if self.ros_version == 1:
            fields["seq"] = seq
        return self.msg("std_msgs/msg/Header", **fields)

    def pose(self, p: Sequence[float], q: Sequence[float]) -> Any:
        """A ``geometry_msgs/Pose``; ``q`` is (x, y, z, w)."""
        return self.msg(
            "geometry_msgs/msg/Pose",
            position=self.msg(
                "geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2])
            ),
            orientation=self.msg(
                "geometry_msgs/msg/Quaternion",
                x=float(q[0]),
                y=float(q[1]),
                z=float(q[2]),
                w=float(q[3]),
            ),
        )

    def twist(self, v: Sequence[float], w: Sequence[float]) -> Any:
        """A ``geometry_msgs/Twist`` from linear ``v`` (m/s) and angular ``w`` (rad/s)."""
        vec = "geometry_msgs/msg/Vector3"
        return self.msg(
            "geometry_msgs/msg/Twist",
            linear=self.msg(vec, x=float(v[0]), y=float(v[1]), z=float(v[2])),
            angular=self.msg(vec, x=float(w[0]), y=float(w[1]), z=float(w[2])),
        )

    def pose_stamped(self, t_ns: int, frame_id: str, p: Sequence[float], q: Sequence[float]) -> Any:
        """A ``geometry_msgs/PoseStamped``."""
        return self.msg(
            "geometry_msgs/msg/PoseStamped",
            header=self.header(t_ns, frame_id),
            pose=self.pose(p, q),
        )

    def twist_stamped(
        self, t_ns: int, frame_id: str, v: Sequence[float], w: Sequence[float]
    ) -> Any:
        """A ``geometry_msgs/TwistStamped``."""
        return self.msg(
            "geometry_msgs/msg/TwistStamped",
            header=self.header(t_ns, frame_id),
            twist=self.twist(v, w),
        )

    def odometry(
        self,
        t_ns: int,
        frame_id: str,
        child_frame_id: str,
        p: Sequence[float],
        q: Sequence[float],
        v_body: Sequence[float],
        w_body: Sequence[float],
    ) -> Any:
        """A ``nav_msgs/Odometry``; the twist is in the child (body) frame (REP 105)."""
        cov = np.zeros(36, dtype=np.float64)
        return self.msg(
            "nav_msgs/msg/Odometry",
            header=self.header(t_ns, frame_id),
            child_frame_id=child_frame_id,
            pose=self.msg(
                "geometry_msgs/msg/PoseWithCovariance", pose=self.pose(p, q), covariance=cov
            ),
            twist=self.msg(
                "geometry_msgs/msg/TwistWithCovariance",
                twist=self.twist(v_body, w_body),
                covariance=cov.copy(),
            ),
        )

    def float64_array(self, values: Sequence[float]) -> Any:
        """A ``std_msgs/Float64MultiArray`` with one dimension."""
        data = np.asarray(values, dtype=np.float64)
        dim = self.msg(
            "std_msgs/msg/MultiArrayDimension", label="", size=len(data), stride=len(data)
        )
        layout = self.msg("std_msgs/msg/MultiArrayLayout", dim=[dim], data_offset=0)
        return self.msg("std_msgs/msg/Float64MultiArray", layout=layout, data=data)

    def string(self, text: str) -> Any:
        """A ``std_msgs/String``."""
        return self.msg("std_msgs/msg/String", data=text)


def normalize_msgtype(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` to rosbags' ``pkg/msg/Type``."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return msgtype


def ros_name(msgtype: str) -> str:
    """``pkg/msg/Type`` to ROS 1's ``pkg/Type``."""
    return msgtype.replace("/msg/", "/")


def to_plain(msg: Any) -> Any:
    """A message object as plain dicts, lists and numbers (for JSON channels)."""
    if dataclasses.is_dataclass(msg) and not isinstance(msg, type):
        return {
            f.name: to_plain(getattr(msg, f.name))
            for f in dataclasses.fields(msg)
            if not f.name.startswith("__")
        }
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [to_plain(v) for v in msg]
    return msg
