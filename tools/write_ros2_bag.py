#!/usr/bin/env python3
"""Writes a ROS 2 bag from a CSV file with the pure-Python `rosbags` package (no ROS).

The bag is what a ROS 2 robot records: an `sensor_msgs/msg/Imu` topic with the gyro
rates, and a `geometry_msgs/msg/QuaternionStamped` (or `PoseStamped`) topic with the
attitude fixes, CDR-encoded, in MCAP storage (or sqlite3 `.db3`, to try the conversion
in docs/import-ros2.md). gyrostar's tests read it back with `import::ros2::Ros2Source`
and demand the CSV's own values.

    tools/write_ros2_bag.py FLIGHT.csv OUT_BAG_DIR --time t_s --rates wx wy wz \\
        [--time-unit s|ns] [--rate-variance COL] [--accel AX AY AZ] [--imu-topic /imu] \\
        [--fix QX QY QZ QW] [--fix-type quaternion|pose] [--fix-topic /attitude] \\
        [--frame-id imu] [--big-endian] [--storage mcap|sqlite3]

Times are exact: the CSV's decimal text becomes integer nanoseconds through `Decimal`
(never a float), the message's header stamp (sec + nanosec) and its log time alike. A
time with more decimals than a nanosecond is an error, not rounded. Values are the CSV
text read by `float()`, the correctly rounded double, as any other exact reader gets.
Fix messages are written for the rows whose fix cells are all non-empty; an Imu message
for the rows whose rate cells are.
"""

from __future__ import annotations

import argparse
import csv
import sys
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

NS_PER_UNIT = {"s": 10**9, "ns": 1}


def time_ns(text: str, unit: str, row: int, column: str) -> int:
    """The cell `text` in `unit` as integer nanoseconds, exactly."""
    try:
        value = Decimal(text.strip()) * NS_PER_UNIT[unit]
    except InvalidOperation:
        sys.exit(f"row {row} column {column}: {text!r} is not a number")
    if value != value.to_integral_value():
        sys.exit(f"row {row} column {column}: {text!r} is finer than a nanosecond")
    if value < 0:
        sys.exit(f"row {row} column {column}: {text!r} is before 1970 (ROS times are >= 0)")
    return int(value)


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("csv", type=Path, help="the CSV file (a header line of column names)")
    p.add_argument("out", type=Path, help="the bag directory to create (must not exist)")
    p.add_argument("--time", required=True, help="the time column")
    p.add_argument("--time-unit", choices=sorted(NS_PER_UNIT), default="s")
    p.add_argument("--rates", nargs=3, required=True, metavar=("WX", "WY", "WZ"),
                   help="the angular velocity columns (rad/s)")
    p.add_argument("--rate-variance", metavar="COL",
                   help="a column whose value goes on the angular_velocity_covariance diagonal")
    p.add_argument("--accel", nargs=3, metavar=("AX", "AY", "AZ"),
                   help="linear acceleration columns (m/s²); without them it is unknown")
    p.add_argument("--imu-topic", default="/imu")
    p.add_argument("--fix", nargs=4, metavar=("QX", "QY", "QZ", "QW"),
                   help="the attitude fix's quaternion columns")
    p.add_argument("--fix-type", choices=["quaternion", "pose"], default="quaternion",
                   help="geometry_msgs/msg/QuaternionStamped or PoseStamped")
    p.add_argument("--fix-topic", default="/attitude")
    p.add_argument("--frame-id", default="imu", help="the header's frame_id")
    p.add_argument("--big-endian", action="store_true", help="CDR_BE instead of CDR_LE")
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    return p.parse_args()


def main() -> None:
    args = parse_args()
    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vector3, Quaternion = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Imu = T["sensor_msgs/msg/Imu"]
    fix_type = {
        "quaternion": "geometry_msgs/msg/QuaternionStamped",
        "pose": "geometry_msgs/msg/PoseStamped",
    }[args.fix_type]

    with args.csv.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"{args.csv}: no rows")
    wanted = [args.time, *args.rates, *(args.accel or []), *(args.fix or [])]
    wanted += [args.rate_variance] if args.rate_variance else []
    missing = [c for c in wanted if c not in rows[0]]
    if missing:
        sys.exit(f"{args.csv}: no column {missing}; columns: {list(rows[0])}")

    def header(stamp_ns: int) -> object:
        sec, nanosec = divmod(stamp_ns, 10**9)
        if sec >= 2**31:
            sys.exit(f"time {stamp_ns} ns does not fit builtin_interfaces/msg/Time (int32 sec)")
        return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=args.frame_id)

    def filled(row: dict[str, str], cols: list[str]) -> bool:
        return all(row[c].strip() != "" for c in cols)

    def encode(msg: object, typename: str) -> bytes:
        return bytes(store.serialize_cdr(msg, typename, little_endian=not args.big_endian))

    unknown = np.zeros(9)
    unknown[0] = -1.0  # ROS: covariance[0] = -1 says "no estimate of this quantity"
    storage = StoragePlugin.MCAP if args.storage == "mcap" else StoragePlugin.SQLITE3
    imus = fixes = 0
    with Writer(args.out, version=9, storage_plugin=storage) as bag:
        imu_conn = bag.add_connection(args.imu_topic, Imu.__msgtype__, typestore=store)
        fix_conn = bag.add_connection(args.fix_topic, fix_type, typestore=store) if args.fix else None
        for k, row in enumerate(rows, start=2):  # line numbers: the header is line 1
            t_ns = time_ns(row[args.time], args.time_unit, k, args.time)
            if filled(row, list(args.rates)):
                rate_cov = np.zeros(9)
                if args.rate_variance and row[args.rate_variance].strip():
                    rate_cov[[0, 4, 8]] = float(row[args.rate_variance])
                if args.accel and filled(row, args.accel):
                    accel = Vector3(*(float(row[c]) for c in args.accel))
                    accel_cov = np.zeros(9)
                else:
                    accel, accel_cov = Vector3(0.0, 0.0, 0.0), unknown.copy()
                imu = Imu(
                    header=header(t_ns),
                    orientation=Quaternion(0.0, 0.0, 0.0, 1.0),
                    orientation_covariance=unknown.copy(),
                    angular_velocity=Vector3(*(float(row[c]) for c in args.rates)),
                    angular_velocity_covariance=rate_cov,
                    linear_acceleration=accel,
                    linear_acceleration_covariance=accel_cov,
                )
                bag.write(imu_conn, t_ns, encode(imu, Imu.__msgtype__))
                imus += 1
            if fix_conn is not None and filled(row, args.fix):
                q = Quaternion(*(float(row[c]) for c in args.fix))
                if args.fix_type == "quaternion":
                    fix = T[fix_type](header=header(t_ns), quaternion=q)
                else:
                    position = T["geometry_msgs/msg/Point"](0.0, 0.0, 0.0)
                    pose = T["geometry_msgs/msg/Pose"](position=position, orientation=q)
                    fix = T[fix_type](header=header(t_ns), pose=pose)
                bag.write(fix_conn, t_ns, encode(fix, fix_type))
                fixes += 1
    print(f"{args.out}: {imus} {args.imu_topic} messages, {fixes} {args.fix_topic} messages")


if __name__ == "__main__":
    main()
