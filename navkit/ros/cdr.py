"""The node's messages as serialized bytes (CDR, the wire format of ROS 2's middlewares):
encoders for what it publishes (``nav_msgs/Path``, ``geometry_msgs/Twist`` and
``TwistStamped``) and decoders for what it receives most often (``sensor_msgs/LaserScan``,
``nav_msgs/Odometry``).

rclpy turns a message object into its C form field by field: a 60-pose ``Path`` costs about
1.1 ms to build from Python objects and 0.3 ms more to publish, and receiving an
``Odometry`` (two 36-element covariance arrays) about 0.09 ms. Written and read here with
numpy, the same bytes take a few microseconds. A general CDR library is no faster here:
``mcap-ros2-support``'s serializer (what ``navkit[record]`` writes bags with) walks the
message as dicts field by field, 1.8 ms for the same 60-pose path against 0.16 ms here
(measured on this project's 2-core machine under load). The format is XCDR1 (OMG CDR, the
representation ROS 2 publishes): a 4-byte encapsulation header (``00 01`` little endian,
``00 00`` big endian), then the fields in order, each aligned to its own size (strings: a
uint32 length with the terminating NUL, then the bytes; sequences: a uint32 count, then the
elements) counted from the end of that header.

The node checks these encoders and decoders against rclpy's own serializer once at start
(:func:`matches_middleware`) and uses message objects where they differ; a received message
in any other representation is handed back as ``None`` for rclpy to deserialize. No ROS
import here.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from navkit.geometry import FloatArray

LE_HEADER = b"\x00\x01\x00\x00"
"""Encapsulation header of little-endian XCDR1 (what every encoder here writes)."""

_ENDIAN = {b"\x00\x01": "<", b"\x00\x00": ">"}
"""Encapsulation identifiers the decoders read (CDR_LE, CDR_BE); others: ``None``."""


def stamp_parts(t: float) -> tuple[int, int]:
    """``t`` [s] (>= 0) as ``builtin_interfaces/Time`` (sec, nanosec), rounded to the
    nanosecond (as :func:`navkit.ros.convert.set_stamp`)."""
    ns = round(t * 1e9)
    return ns // 1_000_000_000, ns % 1_000_000_000


class _Writer:
    """Little-endian XCDR1 body; offsets count from the end of the encapsulation header."""

    def __init__(self) -> None:
        self.buf = bytearray(LE_HEADER)

    @property
    def offset(self) -> int:
        return len(self.buf) - 4

    def align(self, n: int) -> None:
        self.buf += b"\x00" * (-self.offset % n)

    def pack(self, fmt: str, *values: Any) -> None:
        """Values of one size (``fmt`` of one struct code, repeated), aligned to that size."""
        self.align(struct.calcsize("<" + fmt[-1]))
        self.buf += struct.pack("<" + fmt, *values)

    def string(self, s: bytes) -> None:
        self.pack("I", len(s) + 1)
        self.buf += s + b"\x00"

    def header(self, sec: int, nanosec: int, frame: bytes) -> None:
        """``std_msgs/Header``: stamp (int32 sec, uint32 nanosec) and frame_id."""
        self.pack("iI", sec, nanosec)
        self.string(frame)


def _pose_stamped_dtype(frame_len: int, start: int) -> np.dtype[Any]:
    """One ``geometry_msgs/PoseStamped`` of a Path as a record: header (sec, nanosec,
    frame_id of ``frame_len`` bytes with its NUL), then position and orientation (7 float64,
    aligned to 8). ``start``: the element's offset modulo 8 (0 or 4), which sets the padding
    before the float64s; the record ends aligned to 8."""
    pose_at = 12 + frame_len + (-(start + 12 + frame_len) % 8)
    return np.dtype(
        {
            "names": ["sec", "nanosec", "frame_len", "frame", "pose"],
            "formats": ["<i4", "<u4", "<u4", f"S{frame_len}", ("<f8", (7,))],
            "offsets": [0, 4, 8, 12, pose_at],
            "itemsize": pose_at + 56,
        }
    )


def _yaw_quaternions(theta: FloatArray) -> tuple[list[float], list[float]]:
    """(z, w) of the rotations by ``theta`` [rad] about z, with math.sin and math.cos (the
    values :func:`navkit.ros.convert.set_yaw` writes, to the last bit)."""
    half = [0.5 * float(a) for a in theta]
    return [math.sin(h) for h in half], [math.cos(h) for h in half]


def encode_path(poses: FloatArray, t: float, frame: str = "odom") -> bytes:
    """``nav_msgs/Path`` of poses (N, 3) [m, m, rad] stamped ``t`` [s] in ``frame``, every
    pose with the path's header: the bytes rclpy serializes for
    :func:`navkit.ros.convert.path_msg` of the same arguments."""
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    sec, nanosec = stamp_parts(t)
    fb = frame.encode()
    w = _Writer()
    w.header(sec, nanosec, fb)
    w.pack("I", len(p))
    if len(p) == 0:
        return bytes(w.buf)
    qz, qw = _yaw_quaternions(p[:, 2])
    first = _pose_stamped_dtype(len(fb) + 1, w.offset % 8)
    rest = _pose_stamped_dtype(len(fb) + 1, 0)
    parts = [bytes(w.buf)]
    for dtype, rows in ((first, slice(0, 1)), (rest, slice(1, None))):
        n = len(p[rows])
        if n == 0:
            continue
        rec = np.zeros(n, dtype=dtype)
        rec["sec"] = sec
        rec["nanosec"] = nanosec
        rec["frame_len"] = len(fb) + 1
        rec["frame"] = fb
        pose = rec["pose"]
        pose[:, 0] = p[rows, 0]
        pose[:, 1] = p[rows, 1]
        pose[:, 5] = qz[rows]
        pose[:, 6] = qw[rows]
        parts.append(rec.tobytes())
    return b"".join(parts)


def encode_twist(v: float, delta: float, wheelbase: float) -> bytes:
    """``geometry_msgs/Twist`` of :func:`navkit.ros.convert.twist_msg`: linear.x speed
    [m/s], angular.z yaw rate ``v tan(delta) / wheelbase`` [rad/s]."""
    v = float(v)
    return LE_HEADER + struct.pack(
        "<6d", v, 0.0, 0.0, 0.0, 0.0, float(v * math.tan(delta) / wheelbase)
    )


def encode_twist_stamped(v: float, delta: float, t: float, frame: str = "base_link") -> bytes:
    """``geometry_msgs/TwistStamped`` of :func:`navkit.ros.convert.steering_msg`: linear.x
    speed [m/s], angular.z front-wheel angle [rad], stamped ``t`` [s] in ``frame``."""
    w = _Writer()
    w.header(*stamp_parts(t), frame.encode())
    w.pack("6d", float(v), 0.0, 0.0, 0.0, 0.0, float(delta))
    return bytes(w.buf)


class _Reader:
    def __init__(self, data: bytes, endian: str) -> None:
        self.data = data
        self.e = endian
        self.pos = 0  # offset in the body (after the 4-byte header)

    def take(self, fmt: str) -> tuple[Any, ...]:
        size = struct.calcsize("<" + fmt[-1])
        self.pos += -self.pos % size
        out = struct.unpack_from(self.e + fmt, self.data, 4 + self.pos)
        self.pos += struct.calcsize("<" + fmt)
        return out

    def skip_string(self) -> None:
        (n,) = self.take("I")
        self.pos += n

    def array(self, code: str, n: int) -> np.ndarray:
        size = struct.calcsize("<" + code)
        self.pos += -self.pos % size
        out = np.frombuffer(self.data, self.e + code, n, 4 + self.pos)
        self.pos += n * size
        return out


def _reader(data: bytes) -> _Reader | None:
    endian = _ENDIAN.get(bytes(data[:2]))
    return None if endian is None else _Reader(data, endian)


def decode_scan(data: bytes) -> tuple[FloatArray, float, float, float, float, float] | None:
    """(ranges [m], angle_min [rad], angle_increment [rad], range_min [m], range_max [m],
    stamp [s]) of a serialized ``sensor_msgs/LaserScan``, the values of
    :func:`navkit.ros.convert.scan_from_msg`; ``None`` when it is not XCDR1 (or is cut
    short)."""
    r = _reader(data)
    if r is None:
        return None
    try:
        sec, nanosec = r.take("iI")
        r.skip_string()
        a_min, _a_max, a_inc, _t_inc, _scan_time, r_min, r_max = r.take("7f")
        (n,) = r.take("I")
        ranges = r.array("f", n).astype(float)
    except (struct.error, ValueError):
        return None
    stamp = float(sec) + 1e-9 * float(nanosec)
    return ranges, a_min, a_inc, r_min, r_max, stamp


def decode_odom(data: bytes) -> tuple[float, float, float, float, float, float] | None:
    """(x, y, theta, v, yaw rate, stamp) of a serialized ``nav_msgs/Odometry``, the values of
    :func:`navkit.ros.convert.odom_fields`; ``None`` when it is not XCDR1 (or is cut
    short)."""
    r = _reader(data)
    if r is None:
        return None
    try:
        sec, nanosec = r.take("iI")
        r.skip_string()  # header.frame_id
        r.skip_string()  # child_frame_id
        x, y, _z, qx, qy, qz, qw = r.take("7d")
        r.pos += 36 * 8  # pose covariance
        v, _vy, _vz, _wx, _wy, yaw_rate = r.take("6d")
    except struct.error:
        return None
    theta = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return x, y, theta, v, yaw_rate, float(sec) + 1e-9 * float(nanosec)
