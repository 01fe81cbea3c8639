#!/usr/bin/env python3
# Usage: tools/compare_runs.py OLD_DIR NEW_DIR (with tools/requirements.txt installed).
"""Checks that two runs of the same chain of commands wrote the same results: every
MCAP log of OLD_DIR against the one of the same name in NEW_DIR (decoded messages topic
by topic: log time, publish time, sequence, JSON value; metadata records; attachments),
and every JSON file (summaries, reports). Differences that only say where and how fast a
run was are set aside: the directory names themselves, command lines, and the timing
fields named in TIMING. Prints one line per file and exits 1 if anything else differs."""
import json, os, sys
from collections import defaultdict
from mcap.reader import make_reader

TIMING = {"read_s", "fit_s", "filter_s", "write_s", "total_s", "run_s", "load_s",
          "samples_per_s", "elapsed_s", "command_line"}

def normalise(value, root):
    if isinstance(value, dict):
        return {k: normalise(v, root) for k, v in value.items() if k not in TIMING}
    if isinstance(value, list):
        return [normalise(v, root) for v in value]
    if isinstance(value, str):
        text = value.replace(root, "<run>")
        # A JSON document inside a string (the config in the gyrostar record).
        if text[:1] in "{[":
            try:
                return normalise(json.loads(text), root)
            except ValueError:
                pass
        return text
    return value

def load_mcap(path, root):
    topics = defaultdict(list)
    with open(path, "rb") as f:
        r = make_reader(f)
        for _schema, channel, message in r.iter_messages(log_time_order=False):
            topics[channel.topic].append(
                (message.log_time, message.publish_time, message.sequence, message.data))
        meta = {m.name: normalise(dict(m.metadata), root) for m in r.iter_metadata()}
        atts = {a.name: normalise(a.data.decode("utf-8", "replace"), root)
                for a in r.iter_attachments()}
    return topics, meta, atts

def compare_mcap(a, b, ra, rb):
    (ta, ma, aa), (tb, mb, ab) = load_mcap(a, ra), load_mcap(b, rb)
    problems = []
    if set(ta) != set(tb):
        problems.append(f"topics differ: {sorted(set(ta) ^ set(tb))}")
    messages = 0
    for topic in sorted(set(ta) & set(tb)):
        x, y = sorted(ta[topic]), sorted(tb[topic])
        messages += len(x)
        if len(x) != len(y):
            problems.append(f"{topic}: {len(x)} vs {len(y)} messages")
            continue
        bad = sum(1 for (lt, pt, sq, d), (lt2, pt2, sq2, d2) in zip(x, y)
                  if (lt, pt, sq) != (lt2, pt2, sq2)
                  or (d != d2 and normalise(json.loads(d), ra) != normalise(json.loads(d2), rb)))
        if bad:
            problems.append(f"{topic}: {bad} of {len(x)} messages differ")
    for name in sorted(set(ma) | set(mb)):
        if ma.get(name) != mb.get(name):
            problems.append(f"metadata record {name} differs")
    for name in sorted(set(aa) | set(ab)):
        if aa.get(name) != ab.get(name):
            problems.append(f"attachment {name} differs")
    return problems, f"{len(ta)} topics, {messages} messages, {len(ma)} records"

def main():
    old, new = (os.path.abspath(d) for d in sys.argv[1:3])
    ok = True
    for name in sorted(os.listdir(old)):
        a, b = os.path.join(old, name), os.path.join(new, name)
        if name.endswith(".mcap"):
            problems, what = compare_mcap(a, b, old, new)
        elif name.endswith(".json"):
            problems = [] if normalise(json.load(open(a)), old) == normalise(json.load(open(b)), new) else ["values differ"]
            what = "JSON"
        else:
            continue
        print(f"{name}: {'same' if not problems else 'DIFFERENT'} ({what})")
        for p in problems:
            print(f"  {p}")
        ok &= not problems
    sys.exit(0 if ok else 1)

main()
