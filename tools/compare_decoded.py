#!/usr/bin/env python3
# Usage: tools/compare_decoded.py A.mcap B.mcap (with tools/requirements.txt installed).
# Used to check that a faster reconstruct writes the same messages as main.
"""One-off: the decoded messages of two MCAP logs are equal, topic by topic (log time,
publish time, sequence, JSON value), as are metadata records except command lines."""
import json, sys
from collections import defaultdict
from mcap.reader import make_reader

def load(path):
    topics = defaultdict(list)
    with open(path, "rb") as f:
        r = make_reader(f)
        for schema, channel, message in r.iter_messages(log_time_order=False):
            topics[channel.topic].append((message.log_time, message.publish_time, message.sequence, message.data))
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        atts = {a.name: a.data for a in r.iter_attachments()}
    return topics, meta, atts

a, ma, aa = load(sys.argv[1]); b, mb, ab = load(sys.argv[2])
ok = True
if set(a) != set(b):
    print("topics differ", set(a) ^ set(b)); ok = False
for t in sorted(set(a) & set(b)):
    x, y = sorted(a[t]), sorted(b[t])
    if len(x) != len(y):
        print(t, "counts", len(x), len(y)); ok = False; continue
    bad = 0; rawdiff = 0
    for (lt, pt, sq, d), (lt2, pt2, sq2, d2) in zip(x, y):
        if d != d2: rawdiff += 1
        if (lt, pt, sq) != (lt2, pt2, sq2) or json.loads(d) != json.loads(d2):
            bad += 1
            if bad < 3: print(t, lt, sq, d[:120], d2[:120])
    print(f"{t}: {len(x)} messages, {bad} differ in value, {rawdiff} differ in bytes")
    ok &= bad == 0
for name in sorted(set(ma) | set(mb)):
    x, y = dict(ma.get(name, {})), dict(mb.get(name, {}))
    for k in ("command_line",): x.pop(k, None); y.pop(k, None)
    if x != y:
        print("metadata", name, "differs:", {k: (x.get(k), y.get(k)) for k in set(x) | set(y) if x.get(k) != y.get(k)}); ok = False
if aa != ab: print("attachments differ"); ok = False
print("EQUAL" if ok else "DIFFERENT")
sys.exit(0 if ok else 1)
