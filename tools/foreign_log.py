#!/usr/bin/env python3
"""Writes a flight log the way a team outside gyrostar would: with the Python `mcap`
package, from docs/channels.md and conventions.md alone (no gyrostar code), so CI can
show that such a log reconstructs and evaluates.

The flight: a smooth scan (ra drifting at 0.23 deg/s, dec and roll swinging), one ideal
gyro box aligned with star camera 0 (zero misalignment and rotation angles, unit gains,
no lag, no bias) with 40"/s white noise per 100.16 Hz sample, and a star-camera solution
every 40 s at times that do not fall on gyro samples (1.5" on the sky, 48" in roll). It
also writes /truth/attitude at every gyro sample, so `evaluate --truth` can compare.

    tools/.venv/bin/python tools/foreign_log.py OUT.mcap [--duration-s 1800] [--seed 1]

Then `gyrostar reconstruct OUT.mcap -o RECON.mcap` and
`gyrostar evaluate RECON.mcap --truth OUT.mcap --json REPORT.json`; with --check REPORT
this script checks the report against appendix A (see `check`).
"""

import argparse
import json
import math
import os
import random
import sys

from mcap.writer import CompressionType, Writer

RATE_HZ = 100.16
ARCSEC = math.pi / (180.0 * 3600.0)
WHITE_RAD_S = 40.0 * ARCSEC  # per-sample σ at 100.16 Hz (conventions: eq. 2's white level)
SIGMA_SKY_RAD = 1.5 * ARCSEC
SIGMA_ROLL_RAD = 48.0 * ARCSEC
START_NS = 1_357_041_600_000_000_000  # 2013-01-01T12:00:00Z
SCHEMAS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "schemas")


# --- 3x3 rotations as nested lists (conventions §1) --------------------------------------
def rx(a):
    c, s = math.cos(a), math.sin(a)
    return [[1, 0, 0], [0, c, -s], [0, s, c]]


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return [[c, 0, s], [0, 1, 0], [-s, 0, c]]


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def attitude_matrix(ra, dec, roll):
    """A(ra, dec, roll) = Rz(ra)·Rz(−90°)·Rx(dec)·Ry(roll): equatorial_from_camera."""
    return mul(mul(mul(rz(ra), rz(-math.pi / 2)), rx(dec)), ry(roll))


def log_so3(r):
    """The rotation vector of a rotation matrix (small and moderate angles)."""
    cos_angle = max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0))
    angle = math.acos(cos_angle)
    v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]]
    scale = 0.5 if angle < 1e-8 else angle / (2.0 * math.sin(angle))
    return [scale * x for x in v]


# --- the motion ------------------------------------------------------------------------
def true_angles(t):
    ra = 1.0 + math.radians(0.23) * t
    dec = 0.5 + math.radians(3.0) * math.sin(2 * math.pi * t / 80.0)
    roll = math.radians(2.0) * math.sin(2 * math.pi * t / 300.0)
    return ra, dec, roll


def write(path, duration_s, seed):
    rng = random.Random(seed)
    dt = 1.0 / RATE_HZ
    n = int(duration_s * RATE_HZ)
    with open(path, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="", library="foreign_log.py (python mcap)")

        def channel(topic, schema_file):
            with open(os.path.join(SCHEMAS, schema_file), "rb") as f:
                text = f.read()
            name = json.loads(text)["title"]
            schema_id = writer.register_schema(name=name, encoding="jsonschema", data=text)
            return writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)

        gyro = channel("/gyro/A", "GyroRates.json")
        truth = channel("/truth/attitude", "Attitude.json")
        solution = channel("/star_camera/0/solution", "StarCameraSolution.json")
        writer.add_metadata(
            "instrument",
            {
                "gyro_box.A.misalignment_rad": "[0.0, 0.0, 0.0]",
                "gyro_box.A.rotation_rad": "[0.0, 0.0, 0.0]",
                "gyro_box.A.gains": "[1.0, 1.0, 1.0]",
                "gyro_box.A.readout_lag_s": "0.0",
                "gyro_box.A.white_noise_rad_s": repr(WHITE_RAD_S),
                "gyro_box.A.bias_model": "none",
                "star_camera.0.sigma_sky_rad": repr(SIGMA_SKY_RAD),
                "star_camera.0.sigma_roll_rad": repr(SIGMA_ROLL_RAD),
            },
        )

        def put(ch, t_ns, message, publish_ns=None):
            data = json.dumps(message).encode()
            writer.add_message(
                channel_id=ch,
                log_time=t_ns,
                publish_time=publish_ns if publish_ns is not None else t_ns,
                data=data,
            )

        # Solutions every 40 s, 0.37 s after a whole multiple (not on a gyro sample).
        fixes = [40.0 * j + 0.37 for j in range(int(duration_s / 40.0) + 1) if 40.0 * j + 0.37 < duration_s - dt]
        next_fix = 0
        a_now = attitude_matrix(*true_angles(0.0))
        for k in range(n):
            t = k * dt
            t_ns = START_NS + round(t * 1e9)
            ra, dec, roll = true_angles(t)
            # Solutions due before the next gyro sample go in time order.
            while next_fix < len(fixes) and fixes[next_fix] < t:
                tf = fixes[next_fix]
                fra, fdec, froll = true_angles(tf)
                tf_ns = START_NS + round(tf * 1e9)
                put(
                    solution,
                    tf_ns,
                    {
                        "camera": 0,
                        "ra_rad": fra + rng.gauss(0, SIGMA_SKY_RAD / math.cos(fdec)),
                        "dec_rad": fdec + rng.gauss(0, SIGMA_SKY_RAD),
                        "roll_rad": froll + rng.gauss(0, SIGMA_ROLL_RAD),
                        "sigma_ra_rad": SIGMA_SKY_RAD / math.cos(fdec),
                        "sigma_dec_rad": SIGMA_SKY_RAD,
                        "sigma_roll_rad": SIGMA_ROLL_RAD,
                    },
                    publish_ns=tf_ns + 2_000_000_000,
                )
                next_fix += 1
            a_next = attitude_matrix(*true_angles(t + dt))
            # The constant body rate (camera frame = gyro frame here) carrying A(t_k) to
            # A(t_k+1), plus white noise: what the message at t_k holds.
            omega = [x / dt for x in log_so3(mul(transpose(a_now), a_next))]
            put(gyro, t_ns, {"rate_rad_s": [w + rng.gauss(0, WHITE_RAD_S) for w in omega]})
            put(truth, t_ns, {"ra_rad": ra, "dec_rad": dec, "roll_rad": roll})
            a_now = a_next
        writer.finish()


def check(report_path):
    """The reconstruction of this log must sit near appendix A (1-D white noise, here a
    3-D filter on a moving scan: a few per cent above it), and the star-camera and UKF
    figures near the parent difference."""
    report = json.load(open(report_path))
    parent = report["parent_difference"]["rms_arcsec"]
    theory = report["theory"]["white_noise_rms_arcsec"]
    star = report["star_camera_difference"]["rms_arcsec"]
    ukf = report["ukf_estimate"]["rms_arcsec"]
    throws = report["parent_difference"]["n_throws"]
    print(f"foreign log: {throws} throws, parent {parent:.2f}\", appendix A {theory:.2f}\", star camera {star:.2f}\", UKF {ukf:.2f}\"")
    problems = []
    if throws < 20:
        problems.append(f"only {throws} throws")
    if not 0.9 <= parent / theory <= 1.2:
        problems.append(f"parent difference {parent:.2f}\" vs appendix A {theory:.2f}\"")
    for name, value in [("star-camera difference", star), ("UKF estimate", ukf)]:
        if not 0.8 <= value / parent <= 1.25:
            problems.append(f"{name} {value:.2f}\" vs parent difference {parent:.2f}\"")
    if problems:
        sys.exit("foreign log: " + "; ".join(problems))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", nargs="?")
    p.add_argument("--duration-s", type=float, default=1800.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--check", metavar="REPORT", help="check an evaluate --json report of this log instead")
    a = p.parse_args()
    if a.check:
        check(a.check)
    elif a.out:
        if os.path.exists(a.out):
            sys.exit(f"foreign_log.py: {a.out} exists; not overwriting it")
        write(a.out, a.duration_s, a.seed)
    else:
        p.error("give OUT.mcap or --check REPORT")


if __name__ == "__main__":
    main()
