"""The fast path's standard definitions are those of rosbags' type stores."""

from __future__ import annotations

import pytest
from rosbags.typesys import Stores, get_typestore

from impplan_cli.logs.fast.layout import KINDS_OF_TYPE
from impplan_cli.logs.standard_types import STANDARD, signature
from impplan_cli.logs.typestores import DISTROS, _store_name


@pytest.mark.parametrize("distro", DISTROS)
def test_the_standard_signatures_are_each_distributions(distro: str) -> None:
    store = get_typestore(getattr(Stores, _store_name(distro)))
    encoding = "ros1" if distro == "noetic" else "cdr"
    assert set(STANDARD[encoding]) == set(KINDS_OF_TYPE)
    for msgtype, want in STANDARD[encoding].items():
        assert signature(store.fielddefs, msgtype) == want, msgtype


def test_a_changed_definition_has_another_signature() -> None:
    fielddefs = dict(get_typestore(Stores.ROS2_HUMBLE).fielddefs)
    consts, fields = fielddefs["geometry_msgs/msg/Point"]
    fielddefs["geometry_msgs/msg/Point"] = (consts, fields[:2])  # z dropped
    pose = "geometry_msgs/msg/PoseStamped"
    assert signature(fielddefs, pose) != STANDARD["cdr"][pose]
