#!/usr/bin/env python3
"""Prints the metadata records of an MCAP file as the official ``mcap`` Python
package reads them (never with any gyrostar code): a JSON list of
``{"name": ..., "metadata": {...}}`` in the order the reader yields them, then,
with ``--attachments``, a second JSON line listing the attachments as
``{"name", "media_type", "log_time", "create_time", "bytes"}``.

A cross-check of ``gyrostar metadata set``: a record it writes must be seen by
another tool's reader, with its keys.

Usage:
    read_metadata.py FILE.mcap [--attachments]

Exit status: 0 when the file reads, 1 when it does not, 2 on a usage error.
"""

from __future__ import annotations

import argparse
import json
import sys

try:
    from mcap.reader import make_reader
except ImportError as e:  # pragma: no cover - depends on the environment
    print(
        f"read_metadata.py: the `mcap` package is missing ({e}): "
        "pip install -r tools/requirements.txt",
        file=sys.stderr,
    )
    sys.exit(1)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file")
    parser.add_argument("--attachments", action="store_true")
    args = parser.parse_args()
    try:
        with open(args.file, "rb") as f:
            reader = make_reader(f)
            records = [
                {"name": m.name, "metadata": dict(m.metadata)}
                for m in reader.iter_metadata()
            ]
            attachments = [
                {
                    "name": a.name,
                    "media_type": a.media_type,
                    "log_time": a.log_time,
                    "create_time": a.create_time,
                    "bytes": len(a.data),
                }
                for a in reader.iter_attachments()
            ] if args.attachments else None
    except Exception as e:  # the reader's own errors are many kinds
        print(f"read_metadata.py: {args.file}: {e}", file=sys.stderr)
        return 1
    print(json.dumps(records))
    if attachments is not None:
        print(json.dumps(attachments))
    return 0


if __name__ == "__main__":
    sys.exit(main())
