#!/usr/bin/env python3
"""Checks `gyrostar pointing` (detector pointing: RA, Dec and polarisation angle ψ per detector
time and detector) against the truth of a simulated flight, with other people's code only:
the Python `mcap` package reads the logs, `pyarrow` the Parquet, `numpy` interpolates the
attitudes and `astropy` gives the true ψ (a position angle). No gyrostar code is used.

    tools/.venv/bin/python tools/check_pointing.py times --flight FLIGHT.mcap --rate-hz 191 -o TIMES.npy
    gyrostar pointing RECON.mcap --times TIMES.npy --focal-plane FP.json -o POINTING.parquet
    tools/.venv/bin/python tools/check_pointing.py check --flight FLIGHT.mcap --recon RECON.mcap \\
        --focal-plane FP.json --times TIMES.npy --pointing POINTING.parquet \\
        [--sky-tolerance 0.02] [--psi-tolerance 0.10]

`times` writes (np.save, int64, ns since the Unix epoch) detector times from the first
/truth/attitude log time of FLIGHT plus 0.37 s (so they never fall on gyro samples), at
--rate-hz, up to 0.5 s before its last: round(t0 + k·1e9/rate).

`check` slerps /truth/attitude (FLIGHT) and /reconstruction/attitude (RECON) to the detector
times (A(ra, dec, roll) = Rz(ra)·Rz(−90°)·Rx(dec)·Ry(roll), equatorial_from_camera,
conventions §1), puts each detector of FP.json on the sky with the true attitude (line of
sight (tan x, 1, tan y) normalised, polarisation cos p·ẑ + sin p·x̂, in the camera frame or,
with `telescope_from_camera_rad` [r1, r2, r3] (R = Rz(r3)·Ry(r2)·Rx(r1)), in the telescope
frame and taken to the camera frame by Rᵀ), and takes the true ψ from astropy's position angle
(north through east) of the polarisation direction. It then checks the Parquet's layout (columns
t_ns int64, detector string, ra_rad, dec_rad, psi_rad, sigma_ra_rad, sigma_dec_rad,
sigma_psi_rad double; one row per (time, detector), time-major, detectors in FP.json's order)
and compares: per detector the sky error RMS (Dec and cross-Dec pooled, conventions eq. 3) and
the ψ error RMS, against the reconstructed boresight's sky error RMS and the reconstruction's
roll error RMS at the same times. Prints a JSON report; "ok" when every sky ratio is within
--sky-tolerance of 1 and every ψ ratio within --psi-tolerance of 1. Exits 1 when not ok,
2 on a malformed input (the message names the file and the column).
"""

import argparse
import json
import math
import sys

import numpy as np

ARCSEC = math.pi / (180.0 * 3600.0)
TWO_PI = 2.0 * math.pi
OFFSET_NS = 370_000_000  # detector times start 0.37 s after the first truth sample
END_MARGIN_NS = 500_000_000  # and stop 0.5 s before the last
DOUBLE_COLUMNS = ["ra_rad", "dec_rad", "psi_rad", "sigma_ra_rad", "sigma_dec_rad", "sigma_psi_rad"]
TRUTH_TOPIC = "/truth/attitude"
RECON_TOPIC = "/reconstruction/attitude"


class Malformed(Exception):
    """An input that is not what the check expects (exit 2)."""


# --- reading the logs -------------------------------------------------------------------
def log_times(path, topic):
    """The log times of `topic` (int64 ns), without decoding the messages."""
    from mcap.reader import make_reader

    times = []
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(topics=[topic]):
            times.append(message.log_time)
    if not times:
        raise Malformed(f"{path}: no messages on {topic}")
    return np.sort(np.array(times, dtype=np.int64))


def read_attitudes(path, topic, fields):
    """(t_ns int64, {field: float64 array}) of `topic`, sorted by log time."""
    from mcap.reader import make_reader

    times = []
    values = {name: [] for name in fields}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
            if channel.message_encoding != "json":
                raise Malformed(f"{path}: {topic} has message encoding {channel.message_encoding!r}, not json")
            body = json.loads(message.data)
            times.append(message.log_time)
            for name in fields:
                value = body.get(name) if isinstance(body, dict) else None
                if not isinstance(value, (int, float)) or isinstance(value, bool):
                    raise Malformed(
                        f"{path}: {topic} message at log time {message.log_time}: field {name} is {value!r}, not a number"
                    )
                values[name].append(value)
    if len(times) < 2:
        raise Malformed(f"{path}: {topic} has {len(times)} messages; need at least 2 to interpolate")
    t = np.array(times, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    t = t[order]
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise Malformed(f"{path}: {topic} has two messages at log time {int(t[i])}")
    out = {name: np.array(v, dtype=np.float64)[order] for name, v in values.items()}
    for name, v in out.items():
        if not np.all(np.isfinite(v)):
            raise Malformed(f"{path}: {topic} field {name} is not finite")
    return t, out


# --- rotations (numpy; quaternions (w, x, y, z), Hamilton product, active) ----------------
def quat_axis(axis, angle):
    """Quaternions of the active right-handed rotations by `angle` (array) about axis 0/1/2."""
    angle = np.asarray(angle, dtype=np.float64)
    q = np.zeros(angle.shape + (4,))
    q[..., 0] = np.cos(angle / 2.0)
    q[..., 1 + axis] = np.sin(angle / 2.0)
    return q


def quat_mul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def attitude_quat(ra, dec, roll):
    """q of A(ra, dec, roll) = Rz(ra)·Rz(−90°)·Rx(dec)·Ry(roll) (equatorial_from_camera)."""
    q = quat_mul(quat_axis(2, ra), quat_axis(2, np.full_like(np.asarray(ra, dtype=float), -math.pi / 2)))
    q = quat_mul(q, quat_axis(0, dec))
    return quat_mul(q, quat_axis(1, roll))


def rotate(q, v):
    """q·v·q* for quaternions q (N, 4) and one vector v (3,) or vectors (N, 3)."""
    w = q[:, :1]
    r = q[:, 1:]
    t = 2.0 * np.cross(r, np.broadcast_to(v, r.shape))
    return v + w * t + np.cross(r, t)


def rot_matrix(axis, angle):
    c, s = math.cos(angle), math.sin(angle)
    if axis == 0:
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)
    if axis == 1:
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def slerp_at(path, topic, t_ns, quats, at_ns):
    """The series' attitude (unit quaternions) at `at_ns`, by slerp between the two
    neighbouring samples (shortest path). Times outside the series' span are an error."""
    if at_ns[0] < t_ns[0] or at_ns[-1] > t_ns[-1]:
        raise Malformed(
            f"{path}: {topic} spans [{int(t_ns[0])}, {int(t_ns[-1])}] ns; detector times run "
            f"[{int(at_ns[0])}, {int(at_ns[-1])}] ns, outside it"
        )
    i = np.clip(np.searchsorted(t_ns, at_ns, side="right") - 1, 0, len(t_ns) - 2)
    f = (at_ns - t_ns[i]).astype(np.float64) / (t_ns[i + 1] - t_ns[i]).astype(np.float64)
    q0 = quats[i]
    q1 = quats[i + 1].copy()
    dot = np.sum(q0 * q1, axis=1)
    flip = dot < 0.0
    q1[flip] *= -1.0
    dot = np.minimum(np.abs(dot), 1.0)
    theta = np.arccos(dot)
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-12
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) / safe)
    w1 = np.where(small, f, np.sin(f * theta) / safe)
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def radec(d):
    """RA in [0, 2π) and Dec of unit vectors (N, 3)."""
    ra = np.mod(np.arctan2(d[:, 1], d[:, 0]), TWO_PI)
    dec = np.arcsin(np.clip(d[:, 2], -1.0, 1.0))
    return ra, dec


def roll_of(q):
    """Roll of attitudes: the angle of image-up A·ẑ from north toward west at the boresight
    (A·ẑ = cos roll·north + sin roll·west, conventions §1)."""
    b = rotate(q, np.array([0.0, 1.0, 0.0]))
    z = rotate(q, np.array([0.0, 0.0, 1.0]))
    ra, dec = radec(b)
    north = np.stack([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)], axis=1)
    west = np.stack([np.sin(ra), -np.cos(ra), np.zeros_like(ra)], axis=1)
    return np.arctan2(np.sum(z * west, axis=1), np.sum(z * north, axis=1))


def wrap(a):
    """Angles wrapped to [−π, π)."""
    return np.mod(a + math.pi, TWO_PI) - math.pi


def sky_rms_arcsec(ra, dec, ra_true, dec_true):
    """sqrt(mean((Δdec² + (Δra·cos dec)²)/2)) in arcsec: Dec and cross-Dec pooled (eq. 3)."""
    ddec = dec - dec_true
    dxdec = wrap(ra - ra_true) * np.cos(dec_true)
    return float(np.sqrt(np.mean((ddec * ddec + dxdec * dxdec) / 2.0)) / ARCSEC)


def rms_arcsec(delta):
    return float(np.sqrt(np.mean(delta * delta)) / ARCSEC)


# --- inputs ----------------------------------------------------------------------------
def read_focal_plane(path):
    """[(name, offset_rad [x, y], polarisation_rad)], telescope_from_camera matrix or None."""
    try:
        with open(path, encoding="utf-8") as f:
            fp = json.load(f)
    except (OSError, ValueError) as e:
        raise Malformed(f"{path}: {e}")
    detectors = fp.get("detectors") if isinstance(fp, dict) else None
    if not isinstance(detectors, list) or not detectors:
        raise Malformed(f"{path}: 'detectors' is not a non-empty list")
    out = []
    for i, d in enumerate(detectors):
        if not isinstance(d, dict):
            raise Malformed(f"{path}: detectors[{i}] is not an object")
        name = d.get("name")
        offset = d.get("offset_rad")
        pol = d.get("polarization_rad")
        if not isinstance(name, str):
            raise Malformed(f"{path}: detectors[{i}].name is {name!r}, not a string")
        if (
            not isinstance(offset, list)
            or len(offset) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in offset)
        ):
            raise Malformed(f"{path}: detectors[{i}].offset_rad is {offset!r}, not [x, y]")
        if not isinstance(pol, (int, float)) or isinstance(pol, bool) or not math.isfinite(pol):
            raise Malformed(f"{path}: detectors[{i}].polarization_rad is {pol!r}, not a number")
        out.append((name, [float(offset[0]), float(offset[1])], float(pol)))
    names = [d[0] for d in out]
    if len(set(names)) != len(names):
        raise Malformed(f"{path}: detector names are not unique: {names}")
    r = fp.get("telescope_from_camera_rad")
    telescope_from_camera = None
    if r is not None:
        if (
            not isinstance(r, list)
            or len(r) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in r)
        ):
            raise Malformed(f"{path}: telescope_from_camera_rad is {r!r}, not [r1, r2, r3]")
        telescope_from_camera = rot_matrix(2, r[2]) @ rot_matrix(1, r[1]) @ rot_matrix(0, r[0])
    return out, telescope_from_camera


def detector_vectors(offset, pol, telescope_from_camera):
    """Line of sight v and polarisation direction u of a detector in the camera frame."""
    v = np.array([math.tan(offset[0]), 1.0, math.tan(offset[1])])
    v /= np.linalg.norm(v)
    u = np.array([math.sin(pol), 0.0, math.cos(pol)])
    if telescope_from_camera is not None:
        v = telescope_from_camera.T @ v
        u = telescope_from_camera.T @ u
    return v, u


def read_times(path):
    try:
        times = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise Malformed(f"{path}: {e}")
    if times.dtype != np.int64 or times.ndim != 1:
        raise Malformed(f"{path}: times are {times.dtype} with shape {times.shape}, not a 1-D int64 array")
    if len(times) == 0:
        raise Malformed(f"{path}: no times")
    if np.any(np.diff(times) <= 0):
        raise Malformed(f"{path}: times do not increase strictly")
    return times


class Pointing:
    """The Parquet, read one column at a time (3.4 M rows for 1 h at 191 Hz × 5 detectors)."""

    def __init__(self, path, n_times, names):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.path = path
        self.pa = pa
        try:
            self.file = pq.ParquetFile(path)
        except Exception as e:  # pyarrow raises several kinds
            raise Malformed(f"{path}: not a Parquet file ({e})")
        schema = self.file.schema_arrow
        want = {"t_ns": "int64", "detector": "string"}
        want.update({name: "double" for name in DOUBLE_COLUMNS})
        for name, kind in want.items():
            index = schema.get_field_index(name)
            if index < 0:
                raise Malformed(f"{path}: column {name} is missing (columns: {schema.names})")
            t = schema.field(index).type
            ok = {
                "int64": pa.types.is_int64(t),
                "double": pa.types.is_float64(t),
                "string": pa.types.is_string(t)
                or pa.types.is_large_string(t)
                or (pa.types.is_dictionary(t) and (pa.types.is_string(t.value_type) or pa.types.is_large_string(t.value_type))),
            }[kind]
            if not ok:
                raise Malformed(f"{path}: column {name} has type {t}, not {kind}")
        rows = self.file.metadata.num_rows
        if rows != n_times * len(names):
            raise Malformed(
                f"{path}: {rows} rows; want {n_times} times × {len(names)} detectors = {n_times * len(names)} (all columns)"
            )
        self.n_times = n_times
        self.names = names

    def column(self, name):
        col = self.file.read(columns=[name]).column(0)
        if col.null_count:
            raise Malformed(f"{self.path}: column {name} has {col.null_count} nulls")
        return col

    def check_times(self, times):
        t = self.column("t_ns").to_numpy().reshape(self.n_times, len(self.names))
        bad = t != times[:, None]
        if bad.any():
            row = int(np.argmax(bad.ravel()))
            raise Malformed(
                f"{self.path}: column t_ns row {row} is {int(t.ravel()[row])}, want {int(times[row // len(self.names)])} "
                f"(one row per detector time, time-major)"
            )

    def check_detectors(self):
        import pyarrow.compute as pc

        pa = self.pa
        col = self.column("detector")
        if pa.types.is_dictionary(col.type):
            col = col.cast(col.type.value_type)
        want = pa.array(np.tile(np.array(self.names), self.n_times), type=col.type)
        same = pc.equal(col, want)
        if not pc.all(same).as_py():
            row = int(pc.index(same, False).as_py())
            raise Malformed(
                f"{self.path}: column detector row {row} is {col[row].as_py()!r}, want "
                f"{self.names[row % len(self.names)]!r} (detectors in the focal plane's order)"
            )

    def doubles(self, name):
        """The column as (n_times, n_detectors) float64, all finite."""
        v = self.column(name).to_numpy().reshape(self.n_times, len(self.names))
        if not np.all(np.isfinite(v)):
            row = int(np.argmax(~np.isfinite(v).ravel()))
            raise Malformed(f"{self.path}: column {name} row {row} is {v.ravel()[row]}, not finite")
        return v


# --- subcommands -----------------------------------------------------------------------
def cmd_times(args):
    if not args.rate_hz > 0.0 or not math.isfinite(args.rate_hz):
        raise Malformed(f"--rate-hz {args.rate_hz} is not a positive rate")
    t = log_times(args.flight, TRUTH_TOPIC)
    t0 = int(t[0]) + OFFSET_NS
    end = int(t[-1]) - END_MARGIN_NS
    if end < t0:
        raise Malformed(f"{args.flight}: {TRUTH_TOPIC} spans {(int(t[-1]) - int(t[0])) / 1e9} s; too short for detector times")
    n = int(math.floor((end - t0) * args.rate_hz / 1e9)) + 2
    k = np.arange(n, dtype=np.float64)
    times = t0 + np.rint(k * (1e9 / args.rate_hz)).astype(np.int64)
    times = times[times <= end]
    np.save(args.output, times)
    print(
        json.dumps(
            {
                "output": args.output,
                "samples": int(len(times)),
                "rate_hz": args.rate_hz,
                "first_ns": int(times[0]),
                "last_ns": int(times[-1]),
                "truth_first_ns": int(t[0]),
                "truth_last_ns": int(t[-1]),
            },
            indent=1,
        )
    )
    return 0


def cmd_check(args):
    detectors, telescope_from_camera = read_focal_plane(args.focal_plane)
    names = [d[0] for d in detectors]
    times = read_times(args.times)
    pointing = Pointing(args.pointing, len(times), names)
    pointing.check_times(times)
    pointing.check_detectors()

    t_truth, truth = read_attitudes(args.flight, TRUTH_TOPIC, ["ra_rad", "dec_rad", "roll_rad"])
    q_truth = slerp_at(
        args.flight, TRUTH_TOPIC, t_truth, attitude_quat(truth["ra_rad"], truth["dec_rad"], truth["roll_rad"]), times
    )
    del truth
    recon_fields = ["ra_rad", "dec_rad", "roll_rad", "sigma_ra_rad", "sigma_dec_rad", "sigma_roll_rad"]
    t_recon, recon = read_attitudes(args.recon, RECON_TOPIC, recon_fields)
    q_recon = slerp_at(
        args.recon, RECON_TOPIC, t_recon, attitude_quat(recon["ra_rad"], recon["dec_rad"], recon["roll_rad"]), times
    )
    del recon

    # The reconstructed boresight and roll against the truth's, at the detector times.
    y = np.array([0.0, 1.0, 0.0])
    ra_b, dec_b = radec(rotate(q_truth, y))
    ra_rb, dec_rb = radec(rotate(q_recon, y))
    boresight_rms = sky_rms_arcsec(ra_rb, dec_rb, ra_b, dec_b)
    roll_rms = rms_arcsec(wrap(roll_of(q_recon) - roll_of(q_truth)))
    del ra_b, dec_b, ra_rb, dec_rb, q_recon

    ra_p = pointing.doubles("ra_rad")
    dec_p = pointing.doubles("dec_rad")
    psi_p = pointing.doubles("psi_rad")
    for name in DOUBLE_COLUMNS[3:]:
        pointing.doubles(name)  # present, double, finite; not compared

    from astropy import units as u
    from astropy.coordinates import CartesianRepresentation, SkyCoord, UnitSphericalRepresentation

    report_detectors = []
    failures = []
    for j, (name, offset, pol) in enumerate(detectors):
        v, pdir = detector_vectors(offset, pol, telescope_from_camera)
        d = rotate(q_truth, v)
        p = rotate(q_truth, pdir)
        # Truth by astropy: RA, Dec of d, and ψ = the position angle (north through east)
        # of the point a small step from d along the polarisation direction.
        sph = CartesianRepresentation(d.T, unit=u.one).represent_as(UnitSphericalRepresentation)
        ra_t = sph.lon.to_value(u.rad)
        dec_t = sph.lat.to_value(u.rad)
        e = d + 1e-6 * p
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        centre = SkyCoord(ra_t, dec_t, unit=u.rad, frame="icrs")
        step = SkyCoord(CartesianRepresentation(e.T, unit=u.one), frame="icrs")
        psi_t = centre.position_angle(step).to_value(u.rad)
        del sph, e, centre, step, d, p

        sky = sky_rms_arcsec(ra_p[:, j], dec_p[:, j], ra_t, dec_t)
        psi = rms_arcsec(wrap(psi_p[:, j] - psi_t))
        ratio = sky / boresight_rms if boresight_rms > 0 else (1.0 if sky == 0 else None)
        psi_ratio = psi / roll_rms if roll_rms > 0 else (1.0 if psi == 0 else None)
        if ratio is None or abs(ratio - 1.0) > args.sky_tolerance:
            failures.append(
                f"{name}: sky RMS {sky:.3f}\" vs boresight {boresight_rms:.3f}\" (ratio {ratio}, tolerance {args.sky_tolerance})"
            )
        if psi_ratio is None or abs(psi_ratio - 1.0) > args.psi_tolerance:
            failures.append(
                f"{name}: ψ RMS {psi:.3f}\" vs roll {roll_rms:.3f}\" (ratio {psi_ratio}, tolerance {args.psi_tolerance})"
            )
        report_detectors.append(
            {
                "name": name,
                "offset_deg": [math.degrees(offset[0]), math.degrees(offset[1])],
                "sky_rms_arcsec": sky,
                "ratio_to_boresight": ratio,
                "psi_rms_arcsec": psi,
                "psi_ratio_to_roll": psi_ratio,
            }
        )

    report = {
        "detectors": report_detectors,
        "boresight_sky_rms_arcsec": boresight_rms,
        "roll_rms_arcsec": roll_rms,
        "samples": int(len(times)),
        "sky_tolerance": args.sky_tolerance,
        "psi_tolerance": args.psi_tolerance,
        "ok": not failures,
        "failures": failures,
    }
    print(json.dumps(report, indent=1))
    return 0 if not failures else 1


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("times", help="write detector times (int64 ns, np.save)")
    p.add_argument("--flight", required=True, help="the flight log with /truth/attitude")
    p.add_argument("--rate-hz", type=float, required=True)
    p.add_argument("-o", "--output", required=True, help="TIMES.npy")
    p = sub.add_parser("check", help="check a `gyrostar pointing` Parquet against the truth")
    p.add_argument("--flight", required=True, help="the flight log with /truth/attitude")
    p.add_argument("--recon", required=True, help="the reconstruction with /reconstruction/attitude")
    p.add_argument("--focal-plane", required=True, help="FP.json")
    p.add_argument("--times", required=True, help="TIMES.npy (the detector times given to gyrostar pointing)")
    p.add_argument("--pointing", required=True, help="POINTING.parquet")
    p.add_argument("--sky-tolerance", type=float, default=0.02, help="allowed |sky RMS / boresight RMS − 1|")
    p.add_argument("--psi-tolerance", type=float, default=0.10, help="allowed |ψ RMS / roll RMS − 1|")
    args = parser.parse_args()
    try:
        code = cmd_times(args) if args.command == "times" else cmd_check(args)
    except Malformed as e:
        print(json.dumps({"ok": False, "error": str(e)}, indent=1))
        print(f"check_pointing.py: {e}", file=sys.stderr)
        code = 2
    sys.exit(code)


if __name__ == "__main__":
    main()
