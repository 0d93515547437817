"""Decoding a log's raw messages: the methods of :class:`Decoding`, which
:class:`~impplan_cli.logs.reader.Log` has.

ROS 1 and ROS 2 bags decode with rosbags' typestore (the bag's own definitions, else a
distribution's standard types and ``--msg-dir`` folders); MCAP channels by their encoding:
ROS 1 with mcap_ros1, CDR with rosbags from the channel's schema, JSON with :mod:`json`.
A decoder is made once per topic, when the topic is first decoded.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impplan_cli.errors import SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.typestores import default_typestore

Decoder = Callable[[bytes], Any]


@dataclass(frozen=True)
class TopicInfo:
    """What a log holds on one topic.

    Attributes:
        name: The topic name.
        msgtype: The message type as ``pkg/msg/Type``.
        count: Number of messages.
        encoding: Message encoding: ``cdr``, ``ros1`` or ``json``.
    """

    name: str
    msgtype: str
    count: int
    encoding: str


class Decoding:
    """Per-topic decoders of an open log (the attributes below are the log's)."""

    path: Path
    format: LogFormat
    topics: dict[str, TopicInfo]
    _distro: str
    _msg_dirs: tuple[str | Path, ...]
    _decoders: dict[str, Decoder]
    _reader: Any
    _connections: dict[str, list[Any]]
    _channels: dict[str, Any]

    def check_topics(self, topics: Collection[str]) -> None:
        """Raise :class:`SignalError` naming the first topic not in the log, with those that are."""
        for topic in topics:
            if topic not in self.topics:
                raise SignalError(
                    "topic not in log",
                    value=topic,
                    path=self.path,
                    hint=f"topics are: {', '.join(sorted(self.topics))}",
                )

    def decoder(self, topic: str) -> Decoder:
        """A function that turns the raw bytes of ``topic``'s messages into message objects.

        ROS messages decode to rosbags dataclasses (or, for ROS 1 MCAP, mcap_ros1's
        classes); JSON channels to dicts.
        """
        if topic not in self._decoders:
            self.check_topics([topic])
            self._decoders[topic] = self._make_decoder(topic)
        return self._decoders[topic]

    def decode(self, topic: str, data: bytes) -> Any:
        """Decode one message of ``topic``."""
        decoder = self.decoder(topic)
        try:
            return decoder(data)
        except Exception as err:
            info = self.topics[topic]
            missing = str(err).strip("'\"") if isinstance(err, KeyError) else ""
            if "/" in missing and self._msg_dirs:  # a type the definitions name but none define
                hint = (
                    f"no --msg-dir folder ({', '.join(map(str, self._msg_dirs))}) defines "
                    f"{missing}, which {info.msgtype} uses: add its .msg file "
                    f"(<package>/msg/<Name>.msg), or fix the field's type"
                )
            elif self._msg_dirs:
                hint = "check the .msg files of --msg-dir against the recording's, or --distro"
            else:
                hint = "pass --msg-dir with its .msg files or --distro matching the recording"
            raise SignalError(
                f"cannot decode a message on {topic}",
                value=f"{info.msgtype}: {err}",
                path=self.path,
                hint=hint,
            ) from err

    def _make_decoder(self, topic: str) -> Decoder:
        info = self.topics[topic]
        if self.format.is_rosbag:
            reader = self._reader
            msgtype = self._connections[topic][0].msgtype
            if msgtype not in reader.typestore.types:
                raise self._undecodable(info)
            if self.format is LogFormat.ROS1:
                return lambda data: reader.typestore.deserialize_ros1(data, msgtype)
            return lambda data: reader.typestore.deserialize_cdr(data, msgtype)
        channel, schema = self._channels[topic]
        if channel.message_encoding == "json":
            return json.loads
        if schema is None:
            raise self._undecodable(info)
        if channel.message_encoding == "ros1" and schema.encoding == "ros1msg":
            from mcap_ros1.decoder import DecoderFactory as Ros1Factory

            decoder = Ros1Factory().decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise self._undecodable(info)
            return decoder
        if channel.message_encoding == "cdr" and schema.encoding in {"ros2msg", "ros2idl"}:
            return self._cdr_decoder(info, schema)
        raise self._undecodable(info)

    def _cdr_decoder(self, info: TopicInfo, schema: Any) -> Decoder:
        from rosbags.typesys import TypesysError, get_types_from_idl, get_types_from_msg

        store = default_typestore(self._distro, self._msg_dirs)
        text = schema.data.decode()
        try:
            if schema.encoding == "ros2idl":
                types = get_types_from_idl(text)
            else:
                types = get_types_from_msg(text, info.msgtype)
            store.register(types)
        except TypesysError as err:
            raise SignalError(
                f"cannot use the message definition on {info.name}",
                value=" ".join(str(err).split())[:200],
                path=self.path,
                hint="pass --distro matching the recording, or --msg-dir with its .msg files",
            ) from None
        msgtype = info.msgtype
        return lambda data: store.deserialize_cdr(data, msgtype)

    def _undecodable(self, info: TopicInfo) -> SignalError:
        hint = "pass --msg-dir with its .msg files, or map another topic in the profile"
        if self._msg_dirs and "/msg/" in info.msgtype:
            package, _, name = info.msgtype.partition("/msg/")
            hint = (
                f"no --msg-dir folder ({', '.join(map(str, self._msg_dirs))}) defines "
                f"{info.msgtype}: add {package}/msg/{name}.msg to one"
            )
        return SignalError(
            f"no decoder for the messages on {info.name}",
            value=f"{info.msgtype}, encoding {info.encoding}",
            path=self.path,
            hint=hint,
        )
