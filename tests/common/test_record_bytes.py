"""``ros_types.RecordBytes``: a record's serialized bytes read back as rclpy's message."""

from __future__ import annotations

import math

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from wifi_nmpc_common.ros_types import RecordBytes, record_layout
from wifi_nmpc_common.wire import DropReason, PacketRecord


def test_record_bytes_are_rclpys_serialization_and_read_back() -> None:
    encoder = RecordBytes()
    records = [
        PacketRecord(0, 7, 1.25, 0.0123, False, 1.2623, 1.7e9, DropReason.NONE),
        PacketRecord(1, 8, 2.5, math.nan, True, math.nan, 1.7e9, DropReason.INPUT_OVERFLOW),
    ]
    for record in records:
        data = record.to_data()
        expected = serialize_message(Float64MultiArray(layout=record_layout(), data=data))
        encoded = encoder.encode(data)
        # the same length and the same values (the CDR padding after the layout's label
        # is not initialised by rclpy's serializer, so it is not compared byte for byte)
        assert (
            len(encoded) == len(expected)
            and encoded[-8 * len(data) :] == expected[-8 * len(data) :]
        )
        message = deserialize_message(encoded, Float64MultiArray)
        assert message.layout == record_layout()
        read = PacketRecord.from_data(list(message.data))
        assert read is not None
        assert np.array_equal(read.to_data(), data, equal_nan=True)
