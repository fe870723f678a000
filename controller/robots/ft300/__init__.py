"""Robotiq FT300 force/torque sensor over its serial stream (``pyserial``)."""

from controller.robots.ft300.protocol import FrameParser, RawFrame, crc16_modbus, encode_frame
from controller.robots.ft300.sensor import FT300Config, FT300Sensor, StreamHealth, WrenchSample

__all__ = [
    "FT300Config",
    "FT300Sensor",
    "FrameParser",
    "RawFrame",
    "StreamHealth",
    "WrenchSample",
    "crc16_modbus",
    "encode_frame",
]
