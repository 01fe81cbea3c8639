#!/usr/bin/env python3
"""A recording of a known motion, written by pandas as another team's tools would.

The camera frame's attitude (gyrostar's `equatorial_from_camera`, docs/channels.md)
follows a closed form, a scan back and forth with a slow drift and a small roll:

    A(t) = A0 · Rz(phi(t)) · Rx(theta(t)) · Ry(psi(t))

The ideal gyro sample at t_k is the constant body rate that carries A(t_k) to A(t_k+1),
`log(A_kᵀ A_k+1) / dt` (the convention of docs/channels.md), read by an IMU mounted
through `camera_from_imu = Rz(r3)·Ry(r2)·Rx(r1)` and written in deg/s with a constant
bias and white noise of a stated density (per-sample σ = density·√rate). Fixes are the
truth with Gaussian noise on (ra, dec, roll) (σ_dec = σ_sky, σ_ra = σ_sky/cos dec,
σ_roll), written every `--fix-every-s` as w-last quaternions `frame_from_body` of a
star-tracker body whose boresight is its +z and image-up its +y. The truth is written
on every row in the same form. Times are seconds since the start.

    python tools/known_motion.py out.csv --duration-s 7200 --rate-hz 200 --seed 1
    python tools/known_motion.py out.csv --spec spec.json   # also writes the spec

Columns: t, gx, gy, gz (deg/s); qx, qy, qz, qw (fix, empty on other rows);
tx, ty, tz, tw (truth).
"""

import argparse
import json
import math

import numpy as np
import pandas as pd

ARCSEC = math.pi / (180.0 * 3600.0)
START_UTC = "2024-05-01T12:00:00Z"
# camera_from_imu angles (r1, r2, r3), degrees: a mount no ±40° fit would find.
MOUNT_DEG = (30.0, -20.0, 110.0)
# body_from_camera of the star-tracker body (boresight +z, image-up +y): the camera's
# x, y, z axes are the body's −x, +z, +y.
BODY_FROM_CAMERA = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])


def rot(axis, angle):
    """Rotation matrices about x, y or z for an array of angles: shape (n, 3, 3)."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    if axis == "x":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.moveaxis(np.array(rows), [0, 1], [-2, -1])


def attitude_matrix(ra, dec, roll):
    """A(ra, dec, roll) = Rz(ra)·Rz(−90°)·Rx(dec)·Ry(roll)."""
    return rot("z", ra) @ rot("z", -math.pi / 2) @ rot("x", dec) @ rot("y", roll)


def euler(a):
    """(ra, dec, roll) of equatorial_from_camera matrices (n, 3, 3)."""
    dec = np.arcsin(np.clip(a[:, 2, 1], -1.0, 1.0))
    ra = np.mod(np.arctan2(a[:, 1, 1], a[:, 0, 1]), 2 * math.pi)
    roll = np.arctan2(-a[:, 2, 0], a[:, 2, 2])
    return ra, dec, roll


def log_so3(r):
    """Rotation vectors of rotation matrices (n, 3, 3) (angles well below π)."""
    cos = np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    v = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    small = angle < 1e-6
    k = np.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * np.sin(np.where(small, 1.0, angle))))
    return v * k[:, None]


def quaternion_xyzw(r):
    """Unit quaternions (x, y, z, w) of rotation matrices (n, 3, 3), w ≥ 0."""
    w = 0.5 * np.sqrt(np.maximum(0.0, 1.0 + r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]))
    x = 0.5 * np.sqrt(np.maximum(0.0, 1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2]))
    y = 0.5 * np.sqrt(np.maximum(0.0, 1.0 - r[:, 0, 0] + r[:, 1, 1] - r[:, 2, 2]))
    z = 0.5 * np.sqrt(np.maximum(0.0, 1.0 - r[:, 0, 0] - r[:, 1, 1] + r[:, 2, 2]))
    x = np.copysign(x, r[:, 2, 1] - r[:, 1, 2])
    y = np.copysign(y, r[:, 0, 2] - r[:, 2, 0])
    z = np.copysign(z, r[:, 1, 0] - r[:, 0, 1])
    q = np.stack([x, y, z, w], axis=1)
    return q / np.linalg.norm(q, axis=1)[:, None]


def motion(t_s):
    """The camera attitude at times t_s (seconds since the start)."""
    phi = np.radians(10.0) * np.sin(2 * math.pi * t_s / 80.0)
    theta = np.radians(2.0) * np.sin(2 * math.pi * t_s / 1800.0)
    psi = np.radians(0.5) * np.sin(2 * math.pi * t_s / 300.0)
    a0 = attitude_matrix(np.radians(80.0), np.radians(-40.0), np.radians(5.0))
    return a0 @ rot("z", phi) @ rot("x", theta) @ rot("y", psi)


def write(args):
    rng = np.random.default_rng(args.seed)
    n = int(round(args.duration_s * args.rate_hz))
    dt_s = 1.0 / args.rate_hz
    # k / rate, the correctly rounded double of each decimal time, whose shortest text
    # (what pandas writes) is that decimal: 0.175, never 0.17500000000000002.
    t_s = np.arange(n + 1) / args.rate_hz
    a = motion(t_s)
    omega_camera = log_so3(np.transpose(a[:-1], (0, 2, 1)) @ a[1:]) / dt_s
    camera_from_imu = (rot("z", math.radians(MOUNT_DEG[2])) @ rot("y", math.radians(MOUNT_DEG[1]))
                       @ rot("x", math.radians(MOUNT_DEG[0])))
    omega_imu = omega_camera @ camera_from_imu  # rows: (imu_from_camera · ω)ᵀ
    bias = np.array(args.bias_arcsec_s) * ARCSEC
    sigma = args.density_arcsec_sqrt_s * ARCSEC * math.sqrt(args.rate_hz)
    g = omega_imu + bias + rng.normal(0.0, sigma, size=(n, 3))
    g_deg_s = np.degrees(g)

    a = a[:-1]
    t_s = t_s[:-1]
    truth_q = quaternion_xyzw(a @ BODY_FROM_CAMERA.T)
    every = int(round(args.fix_every_s * args.rate_hz))
    fix_rows = np.arange(every // 2, n, every)
    ra, dec, roll = euler(a[fix_rows])
    sky = args.fix_sky_arcsec * ARCSEC
    ra = ra + rng.normal(0.0, 1.0, fix_rows.size) * sky / np.cos(dec)
    dec = dec + rng.normal(0.0, sky, fix_rows.size)
    roll = roll + rng.normal(0.0, args.fix_roll_arcsec * ARCSEC, fix_rows.size)
    fix_q = quaternion_xyzw(attitude_matrix(ra, dec, roll) @ BODY_FROM_CAMERA.T)

    frame = pd.DataFrame({"t": t_s, "gx": g_deg_s[:, 0], "gy": g_deg_s[:, 1], "gz": g_deg_s[:, 2]})
    for i, name in enumerate(["qx", "qy", "qz", "qw"]):
        column = np.full(n, np.nan)
        column[fix_rows] = fix_q[:, i]
        frame[name] = column
    for i, name in enumerate(["tx", "ty", "tz", "tw"]):
        frame[name] = truth_q[:, i]
    frame.to_csv(args.out, index=False)

    if args.spec:
        with open(args.spec, "w") as f:
            json.dump(spec(args), f, indent=2)
            f.write("\n")


def quaternion(columns):
    return {"quaternion": {"columns": columns, "order": "xyzw", "direction": "frame_from_body",
                           "frame": "icrs", "boresight": "+z", "image_up": "+y"}}


def spec(args):
    """The import spec of the CSV this writes."""
    density_rad = args.density_arcsec_sqrt_s * ARCSEC
    return {
        "description": f"tools/known_motion.py, seed {args.seed}, {args.rate_hz} Hz",
        "time": {"column": "t", "unit": "s", "epoch": START_UTC},
        "gyro": {"columns": ["gx", "gy", "gz"], "unit": "deg/s",
                 "to_camera": {"angles_deg": list(MOUNT_DEG)}},
        "fixes": [{"camera": 0, "attitude": quaternion(["qx", "qy", "qz", "qw"]),
                   "sigma": {"sky_arcsec": args.fix_sky_arcsec, "roll_arcsec": args.fix_roll_arcsec}}],
        "truth": {"attitude": quaternion(["tx", "ty", "tz", "tw"])},
        "instrument": {
            "gyro_box.A.gains": [1.0, 1.0, 1.0],
            "gyro_box.A.readout_lag_s": 0.0,
            "gyro_box.A.white_noise_rad_s_per_sqrt_hz": density_rad,
            "gyro_box.A.bias_model": "random_walk",
            "gyro_box.A.bias_random_walk_rad_s_per_sqrt_s": args.bias_walk_arcsec_s_sqrt_s * ARCSEC,
        },
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out")
    p.add_argument("--spec", help="also write the import spec here")
    p.add_argument("--duration-s", type=float, default=7200.0)
    p.add_argument("--rate-hz", type=float, default=200.0)
    p.add_argument("--fix-every-s", type=float, default=40.0)
    p.add_argument("--fix-sky-arcsec", type=float, default=1.5)
    p.add_argument("--fix-roll-arcsec", type=float, default=48.0)
    p.add_argument("--density-arcsec-sqrt-s", type=float, default=4.0)
    p.add_argument("--bias-arcsec-s", type=float, nargs=3, default=[5.0, -3.0, 8.0])
    p.add_argument("--bias-walk-arcsec-s-sqrt-s", type=float, default=0.01)
    p.add_argument("--seed", type=int, default=1)
    write(p.parse_args())


if __name__ == "__main__":
    main()
