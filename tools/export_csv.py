#!/usr/bin/env python3
"""Exports a gyrostar flight log to CSV files and an import spec, with the Python `mcap`
package (no gyrostar code), as a team moving a flight between tools would; `gyrostar
import csv` takes it back.

    tools/.venv/bin/python tools/export_csv.py FLIGHT.mcap OUTDIR

writes OUTDIR/gyro.csv (`t_ns, g1, g2, g3`: the log time in ns since the Unix epoch, the
rates in rad/s), OUTDIR/solutions_N.csv per star camera (`t_ns, ra, dec, roll,
sigma_ra, sigma_dec, sigma_roll`, rad), OUTDIR/gps.csv (`t_ns, lat, lon, alt`) when the
log has /gps, and OUTDIR/spec.json, whose `instrument` holds the log's `instrument`
record. Floats are written by `repr`, which reads back to the same double.
"""

import argparse
import csv
import json
import os
import sys

from mcap.reader import make_reader


def read(path):
    """The messages of the channels the export needs, by topic, and the instrument record."""
    wanted = {"/gyro/A": [], "/gps": []}
    solutions = {}
    instrument = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(log_time_order=True):
            topic = channel.topic
            if topic in wanted:
                wanted[topic].append((message.log_time, json.loads(message.data)))
            elif topic.startswith("/star_camera/") and topic.endswith("/solution"):
                camera = int(topic.split("/")[2])
                solutions.setdefault(camera, []).append((message.log_time, json.loads(message.data)))
        for record in reader.iter_metadata():
            if record.name == "instrument":
                instrument = dict(record.metadata)
    return wanted, solutions, instrument


def value(text):
    """A metadata value as JSON would hold it: a number or array, else the string."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("flight")
    p.add_argument("outdir")
    args = p.parse_args()
    os.makedirs(args.outdir, exist_ok=True)
    streams, solutions, instrument = read(args.flight)
    if not streams["/gyro/A"]:
        sys.exit(f"{args.flight}: no /gyro/A messages")
    write_csv(os.path.join(args.outdir, "gyro.csv"), ["t_ns", "g1", "g2", "g3"],
              ([t] + m["rate_rad_s"] for t, m in streams["/gyro/A"]))
    time = {"column": "t_ns", "unit": "ns", "epoch": "unix"}
    fixes = []
    for camera, rows in sorted(solutions.items()):
        name = f"solutions_{camera}.csv"
        write_csv(os.path.join(args.outdir, name),
                  ["t_ns", "ra", "dec", "roll", "sigma_ra", "sigma_dec", "sigma_roll"],
                  ([t, m["ra_rad"], m["dec_rad"], m["roll_rad"], m["sigma_ra_rad"],
                    m["sigma_dec_rad"], m["sigma_roll_rad"]] for t, m in rows))
        fixes.append({"file": name, "camera": camera,
                      "attitude": {"radec": {"columns": ["ra", "dec", "roll"], "unit": "rad"}},
                      "sigma": {"columns": ["sigma_ra", "sigma_dec", "sigma_roll"], "unit": "rad"}})
    spec = {
        "description": f"exported from {os.path.basename(args.flight)} by tools/export_csv.py",
        "time": time,
        "gyro": {"file": "gyro.csv", "columns": ["g1", "g2", "g3"], "unit": "rad/s",
                 "to_camera": {"axes": ["+x", "+y", "+z"]}},
        "fixes": fixes,
        "instrument": {k: value(v) for k, v in sorted(instrument.items())
                       if not k.startswith("gyro_box.A.rotation") and not k.startswith("gyro_box.A.misalignment")},
    }
    if streams["/gps"]:
        write_csv(os.path.join(args.outdir, "gps.csv"), ["t_ns", "lat", "lon", "alt"],
                  ([t, m["lat_deg"], m["lon_deg"], m["alt_m"]] for t, m in streams["/gps"]))
        spec["gps"] = {"file": "gps.csv", "columns": ["lat", "lon", "alt"]}
    with open(os.path.join(args.outdir, "spec.json"), "w") as f:
        json.dump(spec, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
