"""The ROS 2 messages the node reads and writes, as Cyclone DDS types with ROS 2's DDS names.

    from svae_lab.ros2.messages import TYPES
    scan = TYPES["sensor_msgs/msg/LaserScan"].deserialize(cdr_bytes)   # a ROS 2 bag's bytes
    TYPES["std_msgs/msg/Int8"](data=2).serialize()                     # what goes on the wire

ROS 2's rosidl maps `pkg/msg/Type` to the DDS type `pkg::msg::dds_::Type_`, with the fields in
the message definition's order, and rmw_cyclonedds_cpp writes it as plain (XCDR1) CDR, little
endian, after the 4-byte encapsulation header `00 01 00 00`. A final struct without optional
members is what Cyclone's Python binding serialises that way by default;
tests/unit/ros/test_ros2_wire.py checks the bytes against `rosbags`' ROS 2 serializer. A message
without fields (`Empty`) has the one-byte member rosidl gives it, since IDL structs cannot be empty.
(No `from __future__ import annotations` here: the binding reads the field types from the
annotations, as types.)
"""

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float32, float64, int8, int32, sequence, uint8, uint32


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = field(default_factory=Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = field(default_factory=list)
    intensities: sequence[float32] = field(default_factory=list)


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class Float32MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float32MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float32] = field(default_factory=list)


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float64] = field(default_factory=list)


@dataclass
class Int8(IdlStruct, typename="std_msgs::msg::dds_::Int8_"):
    data: int8 = 0


@dataclass
class Empty(IdlStruct, typename="std_msgs::msg::dds_::Empty_"):
    structure_needs_at_least_one_member: uint8 = 0


TYPES: dict[str, type[IdlStruct]] = {
    "sensor_msgs/msg/LaserScan": LaserScan,
    "sensor_msgs/msg/JointState": JointState,
    "std_msgs/msg/Float32MultiArray": Float32MultiArray,
    "std_msgs/msg/Float64MultiArray": Float64MultiArray,
    "std_msgs/msg/Int8": Int8,
    "std_msgs/msg/Empty": Empty,
}
"""ROS 2 type name → Cyclone type: what the node subscribes to (scans, wheels, resets) and
publishes (classes and decisions as Int8, probabilities as Float32MultiArray)."""
WHEEL_TYPES = ("sensor_msgs/msg/JointState", "std_msgs/msg/Float32MultiArray",
               "std_msgs/msg/Float64MultiArray")  # fmt: skip
