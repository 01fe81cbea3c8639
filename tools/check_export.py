#!/usr/bin/env python3
"""Checks a `gyrostar export` directory against the log it came from, with other people's
readers only: the Python `mcap` package decodes the log (json.loads per message), and
`pyarrow` (Parquet), `pandas` (CSV) or `json` (NDJSON) read the tables.

    tools/.venv/bin/python tools/check_export.py LOG.mcap EXPORT_DIR

For every table in EXPORT_DIR/export.json: one row per message of its topic in the span,
in file order; the time columns equal to the message's log time, publish time and
sequence; every cell equal to the value at its dotted path in the message's JSON (a
missing leaf or null as null), floats to the bit. Prints a JSON summary; exits 1 on any
difference, naming the table, row and column.
"""

import argparse
import json
import math
import os
import sys

from mcap.reader import make_reader


def flatten(value, path, out):
    """The leaves of a JSON value by dotted path, in document order (as gyrostar's)."""
    if isinstance(value, dict):
        for key, child in value.items():
            flatten(child, f"{path}.{key}" if path else str(key), out)
    elif isinstance(value, list):
        for i, child in enumerate(value):
            flatten(child, f"{path}.{i}" if path else str(i), out)
    else:
        out[path if path else "value"] = value


def same(got, want, kind):
    """Whether a table's cell holds the message's leaf."""
    if want is None:
        return got is None or (isinstance(got, float) and math.isnan(got))
    if got is None:
        return False
    if kind == "float":
        return isinstance(got, float) and got == float(want)
    if kind == "int":
        return not isinstance(got, bool) and int(got) == want and float(got) == float(want)
    if kind == "bool":
        return bool(got) == want and isinstance(want, bool)
    if kind == "text":
        if isinstance(want, str):
            return got == want
        if isinstance(want, bool):
            return got == ("true" if want else "false")
        return float(got) == float(want)
    return False


def messages(log_path, topic, start_ns, end_ns):
    """(log_time, publish_time, sequence, leaves) of `topic` in file order."""
    with open(log_path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(
            topics=[topic], log_time_order=False
        ):
            if start_ns is not None and message.log_time < start_ns:
                continue
            if end_ns is not None and message.log_time >= end_ns:
                continue
            leaves = {}
            flatten(json.loads(message.data), "", leaves)
            yield message.log_time, message.publish_time, message.sequence, leaves


def read_rows(path, fmt, names):
    """The table's rows as lists of Python values, in `names` order."""
    if fmt == "parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        if table.column_names != names:
            raise SystemExit(f"{path}: columns {table.column_names} != {names}")
        columns = [table.column(n).to_pylist() for n in names]
        return [list(row) for row in zip(*columns)]
    if fmt == "csv":
        import pandas as pd

        frame = pd.read_csv(path, low_memory=False)
        if list(frame.columns) != names:
            raise SystemExit(f"{path}: columns {list(frame.columns)} != {names}")
        rows = []
        for row in frame.itertuples(index=False, name=None):
            rows.append([None if (isinstance(v, float) and math.isnan(v)) else v for v in row])
        return rows
    if fmt == "ndjson":
        rows = []
        with open(path, encoding="utf-8") as f:
            for line in f:
                obj = json.loads(line)
                if list(obj.keys()) != names:
                    raise SystemExit(f"{path}: keys {list(obj.keys())} != {names}")
                rows.append([obj[n] for n in names])
        return rows
    raise SystemExit(f"unknown format {fmt}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("log")
    parser.add_argument("export_dir")
    args = parser.parse_args()
    with open(os.path.join(args.export_dir, "export.json"), encoding="utf-8") as f:
        manifest = json.load(f)
    fmt = manifest["format"]
    time_columns = manifest["time_columns"]
    summary = {"format": fmt, "tables": {}}
    failures = []
    for table in manifest["tables"]:
        names = time_columns + [c["name"] for c in table["columns"]]
        kinds = {c["name"]: c["type"] for c in table["columns"]}
        path = os.path.join(args.export_dir, table["file"])
        rows = read_rows(path, fmt, names)
        expected = list(
            messages(args.log, table["topic"], manifest["start_ns"], manifest["end_ns"])
        )
        bad = 0
        if len(rows) != len(expected) or len(rows) != table["rows"]:
            failures.append(
                f"{table['topic']}: {len(rows)} rows in {path}, {table['rows']} in export.json, "
                f"{len(expected)} messages in the log"
            )
        for i, (row, (log_time, publish_time, sequence, leaves)) in enumerate(zip(rows, expected)):
            if [int(row[0]), int(row[1]), int(row[2])] != [log_time, publish_time, sequence]:
                bad += 1
                failures.append(f"{table['topic']} row {i}: times {row[:3]} != {[log_time, publish_time, sequence]}")
                continue
            extra = set(leaves) - set(kinds)
            if extra:
                bad += 1
                failures.append(f"{table['topic']} row {i}: leaves {sorted(extra)} have no column")
            for name, got in zip(names[3:], row[3:]):
                want = leaves.get(name)
                if not same(got, want, kinds[name]):
                    bad += 1
                    if bad <= 5:
                        failures.append(
                            f"{table['topic']} row {i} column {name}: {got!r} != {want!r}"
                        )
        summary["tables"][table["topic"]] = {
            "rows": len(rows),
            "messages": len(expected),
            "cells_checked": len(rows) * (len(names) - 3),
            "mismatches": bad,
        }
    summary["ok"] = not failures
    summary["failures"] = failures[:50]
    print(json.dumps(summary, indent=1))
    sys.exit(0 if not failures else 1)


if __name__ == "__main__":
    main()
