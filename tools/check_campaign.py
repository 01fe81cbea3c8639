#!/usr/bin/env python3
"""Checks two merged campaign tables (`gyrostar campaign merge -o TABLE`) hold the same
runs with equal figures: TABLE.parquet read by pyarrow, TABLE.csv by pandas, the two
agreeing with each other; TABLE.summary.json and TABLE.svg present and well formed; the
gyrostar version and the campaign file's SHA-256 recorded in the Parquet metadata and in
every row.

Usage: check_campaign.py TABLE_A TABLE_B [--runs N]
"""
import argparse
import json
import math
import sys
import xml.etree.ElementTree as ET

import pandas as pd
import pyarrow.parquet as pq


def load(stem):
    table = pq.read_table(stem + ".parquet")
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    for key in ("gyrostar.version", "gyrostar.campaign_sha256", "gyrostar.campaign"):
        if key not in meta:
            sys.exit(f"{stem}.parquet: no `{key}` in its metadata")
    frame = table.to_pandas()
    csv = pd.read_csv(stem + ".csv")
    if list(csv.columns) != list(frame.columns):
        sys.exit(f"{stem}: the CSV's columns {list(csv.columns)} are not the Parquet's {list(frame.columns)}")
    for column in frame.columns:
        a, b = frame[column].tolist(), csv[column].tolist()
        for x, y in zip(a, b):
            if isinstance(x, float) or isinstance(y, float):
                x, y = float(x), float(y)
                if not (x == y or (math.isnan(x) and math.isnan(y))):
                    sys.exit(f"{stem}: column {column}: the CSV has {y}, the Parquet {x}")
            elif str(x) != str(y):
                sys.exit(f"{stem}: column {column}: the CSV has {y}, the Parquet {x}")
    if set(frame["campaign_sha256"]) != {meta["gyrostar.campaign_sha256"]}:
        sys.exit(f"{stem}: rows of another campaign file")
    summary = json.load(open(stem + ".summary.json"))
    if summary["campaign_sha256"] != meta["gyrostar.campaign_sha256"]:
        sys.exit(f"{stem}.summary.json: another campaign's hash")
    if summary["merged"] != len(frame):
        sys.exit(f"{stem}.summary.json: {summary['merged']} runs merged, the table has {len(frame)}")
    root = ET.parse(stem + ".svg").getroot()
    if not root.tag.endswith("svg"):
        sys.exit(f"{stem}.svg: not an SVG")
    return frame, meta, summary


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--runs", type=int)
    args = ap.parse_args()
    a, meta_a, _ = load(args.a)
    b, meta_b, _ = load(args.b)
    if args.runs is not None and (len(a) != args.runs or len(b) != args.runs):
        sys.exit(f"{len(a)} and {len(b)} rows, not {args.runs}")
    if meta_a != meta_b:
        sys.exit(f"the tables' metadata differ: {meta_a} / {meta_b}")
    if list(a.columns) != list(b.columns):
        sys.exit("the tables' columns differ")
    figures = [c for c in a.columns if c.endswith("_arcsec")]
    if not figures:
        sys.exit("no figure columns")
    available = 0
    for column in a.columns:
        for k, (x, y) in enumerate(zip(a[column], b[column])):
            same = x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
            if not same:
                sys.exit(f"row {k} (shard {a['shard'][k]}): {column} is {x} in {args.a}, {y} in {args.b}")
            if column in figures and not (isinstance(x, float) and math.isnan(x)):
                available += 1
    if available == 0:
        sys.exit("every figure unavailable: the comparison would prove nothing")
    print(json.dumps({"ok": True, "rows": len(a), "figures_compared": available,
                      "columns": len(a.columns), "gyrostar_version": meta_a["gyrostar.version"]}))


if __name__ == "__main__":
    main()
