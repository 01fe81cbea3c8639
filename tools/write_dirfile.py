#!/usr/bin/python3
"""Writes a GetData dirfile from a CSV file with GetData itself (pygetdata), so tests can
read with gyrostar's `import dirfile` a dirfile holding the same values as a CSV.

    /usr/bin/python3 tools/write_dirfile.py CSV OUT_DIR [--field COLUMN[=NAME][:TYPE] ...]
        [--spf N] [--append]

Every `--field` makes the CSV column COLUMN a RAW field NAME (default: COLUMN) of GetData
type TYPE (default FLOAT64; UINT8 ... INT64, FLOAT32, FLOAT64). Without `--field` every
column becomes a FLOAT64 field of its own name. One frame is `--spf` rows (default 1), so
the CSV must hold a whole number of frames. An empty cell is NaN in a float field and an
error in an integer one. Integers are parsed as integers (an INT64 time in nanoseconds
stays exact), floats with Python's correctly rounded `float()`, as Rust's `str::parse`.

The dirfile is created (it must not exist) unless `--append` adds the fields to an
existing one: so a second CSV at another rate, e.g. 10 rows at spf 1 beside 40 at spf 4,
makes a dirfile whose fields differ in samples per frame. The first field written is the
reference field, which decides the dirfile's frame count.

Runs with Debian's /usr/bin/python3 and its python3-pygetdata (which brings numpy).
"""

import argparse
import csv
import sys

try:
    import numpy as np
    import pygetdata as gd
except ImportError as exc:
    sys.exit(f"write_dirfile.py: {exc}: install python3-pygetdata (Debian) and run with /usr/bin/python3")

# GetData type name -> (pygetdata type code, numpy dtype, integer range or None).
TYPES = {
    "UINT8": (gd.UINT8, np.uint8, (0, 2**8 - 1)),
    "INT8": (gd.INT8, np.int8, (-(2**7), 2**7 - 1)),
    "UINT16": (gd.UINT16, np.uint16, (0, 2**16 - 1)),
    "INT16": (gd.INT16, np.int16, (-(2**15), 2**15 - 1)),
    "UINT32": (gd.UINT32, np.uint32, (0, 2**32 - 1)),
    "INT32": (gd.INT32, np.int32, (-(2**31), 2**31 - 1)),
    "UINT64": (gd.UINT64, np.uint64, (0, 2**64 - 1)),
    "INT64": (gd.INT64, np.int64, (-(2**63), 2**63 - 1)),
    "FLOAT32": (gd.FLOAT32, np.float32, None),
    "FLOAT64": (gd.FLOAT64, np.float64, None),
}


def parse_field(spec):
    """`COLUMN[=NAME][:TYPE]` -> (column, field name, type name)."""
    column, _, type_name = spec.partition(":")
    type_name = (type_name or "FLOAT64").upper()
    if type_name not in TYPES:
        raise argparse.ArgumentTypeError(f"--field {spec}: type {type_name} is not one of {', '.join(TYPES)}")
    column, _, name = column.partition("=")
    if not column:
        raise argparse.ArgumentTypeError(f"--field {spec}: no column")
    return column, name or column, type_name


def read_csv(path):
    """The header and the columns of the CSV file, as text."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        sys.exit(f"{path}: empty, no header")
    header = [h.strip() for h in rows[0]]
    body = rows[1:]
    for i, row in enumerate(body, start=2):
        if len(row) != len(header):
            sys.exit(f"{path} line {i}: {len(row)} cells, the header has {len(header)}")
    return header, {name: [row[j] for row in body] for j, name in enumerate(header)}


def values(path, column, cells, type_name):
    """The column's cells as a numpy array of the field's type."""
    _, dtype, bounds = TYPES[type_name]
    out = []
    for line, text in enumerate(cells, start=2):
        text = text.strip()
        where = f"{path} line {line} column {column}"
        if bounds is None:
            try:
                out.append(float(text) if text else float("nan"))
            except ValueError:
                sys.exit(f"{where}: {text!r} is not a number")
        else:
            try:
                value = int(text)
            except ValueError:
                sys.exit(f"{where}: {text!r} is not an integer ({type_name} has no empty value)")
            if not bounds[0] <= value <= bounds[1]:
                sys.exit(f"{where}: {value} is outside {type_name}")
            out.append(value)
    return np.array(out, dtype=dtype)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("csv", help="the CSV file, a header line then one row per sample")
    parser.add_argument("out", help="the dirfile directory to write")
    parser.add_argument("--field", action="append", type=parse_field, default=[],
                        metavar="COLUMN[=NAME][:TYPE]", help="a column to write as a field (repeatable)")
    parser.add_argument("--spf", type=int, default=1, help="samples (CSV rows) per frame, default 1")
    parser.add_argument("--append", action="store_true", help="add the fields to an existing dirfile")
    args = parser.parse_args()

    header, columns = read_csv(args.csv)
    fields = args.field or [(name, name, "FLOAT64") for name in header]
    for column, _, _ in fields:
        if column not in columns:
            sys.exit(f"{args.csv}: no column {column}; its columns: {', '.join(header)}")
    rows = len(next(iter(columns.values()), []))
    if args.spf < 1 or rows % args.spf != 0:
        sys.exit(f"{args.csv}: {rows} rows are not a whole number of frames of --spf {args.spf}")

    flags = gd.RDWR | (0 if args.append else gd.CREAT | gd.EXCL)
    try:
        dirfile = gd.dirfile(args.out, flags)
        for column, name, type_name in fields:
            data = values(args.csv, column, columns[column], type_name)
            code = TYPES[type_name][0]
            dirfile.add(gd.entry(gd.RAW_ENTRY, name, 0, (code, args.spf)))
            written = dirfile.putdata(name, data, code) if rows else 0
            if written != rows:
                sys.exit(f"{args.out}: field {name}: GetData wrote {written} of {rows} samples")
        dirfile.close()
    except gd.DirfileError as exc:
        message = exc.args[0] if exc.args else exc
        if isinstance(message, bytes):
            message = message.decode(errors="replace")
        sys.exit(f"{args.out}: GetData: {message}")
    print(f"{args.out}: {len(fields)} fields, {rows} samples each, {rows // args.spf} frames of {args.spf}")


if __name__ == "__main__":
    main()
