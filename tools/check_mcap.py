#!/usr/bin/env python3
"""Check a MeshMimic `recording.mcap` with the reference Python reader.

Usage: check_mcap.py FILE [--sample N]

Needs `mcap` (1.6) and `jsonschema`. Reads FILE with `mcap.reader.make_reader(...,
validate_crcs=True)`, checks that every channel has a `jsonschema` schema and `json`
message encoding, parses every message as JSON and validates it with
`jsonschema.validate` against its channel's schema (with --sample N: at most N messages
per channel are validated, spread evenly; all are still parsed), checks that a message's
`timestamp` (when it has one) equals its log time, and that the summary's message counts
equal the messages read.

Prints one JSON line on stdout: {"ok", "messages", "invalid", "library", "profile",
"channels": {topic: {"schema", "messages", "validated"}}, "errors": [...]}; exits 1 when
anything failed, 0 otherwise.
"""

import argparse
import json
import sys

import jsonschema
from mcap.reader import make_reader


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file")
    ap.add_argument("--sample", type=int, default=0,
                    help="validate at most N messages per channel (0: all)")
    args = ap.parse_args()

    errors = []
    with open(args.file, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None:
            errors.append("no summary section")
            counts = {}
        else:
            counts = dict(summary.statistics.channel_message_counts) if summary.statistics else {}
        totals = {}
        if summary is not None:
            for ch in summary.channels.values():
                totals[ch.topic] = counts.get(ch.id, 0)
        validators = {}
        channels = {}
        seen = {}
        invalid = 0
        for schema, channel, message in reader.iter_messages():
            topic = channel.topic
            info = channels.setdefault(topic, {
                "schema": schema.name if schema else None, "messages": 0, "validated": 0})
            info["messages"] += 1
            if schema is None:
                if topic not in seen:
                    errors.append(f"{topic}: no schema")
                seen[topic] = True
                continue
            if topic not in validators:
                if schema.encoding != "jsonschema":
                    errors.append(f"{topic}: schema encoding {schema.encoding!r}, expected 'jsonschema'")
                if channel.message_encoding != "json":
                    errors.append(f"{topic}: message encoding {channel.message_encoding!r}, expected 'json'")
                try:
                    s = json.loads(schema.data)
                    jsonschema.Draft7Validator.check_schema(s)
                    if s.get("title") != schema.name:
                        errors.append(f"{topic}: schema title {s.get('title')!r} != name {schema.name!r}")
                    validators[topic] = s
                except Exception as e:  # noqa: BLE001 - report any schema problem
                    errors.append(f"{topic}: bad schema {schema.name}: {e}")
                    validators[topic] = None
            try:
                msg = json.loads(message.data)
            except ValueError as e:
                invalid += 1
                errors.append(f"{topic}: message at {message.log_time} is not JSON: {e}")
                continue
            ts = msg.get("timestamp") if isinstance(msg, dict) else None
            if isinstance(ts, dict) and ts.get("sec", 0) * 10**9 + ts.get("nsec", 0) != message.log_time:
                errors.append(f"{topic}: timestamp {ts} != log time {message.log_time}")
            s = validators.get(topic)
            if s is None:
                continue
            n_total = totals.get(topic, 0)
            k = info["messages"] - 1
            if args.sample > 0 and n_total > args.sample:
                # Validate an evenly spread subset, always the first and the last.
                stride = (n_total - 1) / (args.sample - 1) if args.sample > 1 else n_total
                if not any(round(i * stride) == k for i in range(args.sample)):
                    continue
            try:
                jsonschema.validate(msg, s)
                info["validated"] += 1
            except jsonschema.ValidationError as e:
                invalid += 1
                if invalid <= 20:
                    errors.append(f"{topic}: message at {message.log_time}: {e.message}")
        for topic, n in totals.items():
            got = channels.get(topic, {}).get("messages", 0)
            if got != n:
                errors.append(f"{topic}: summary says {n} messages, read {got}")
    out = {
        "ok": not errors,
        "messages": sum(c["messages"] for c in channels.values()),
        "invalid": invalid,
        "library": header.library,
        "profile": header.profile,
        "channels": channels,
        "errors": errors,
    }
    print(json.dumps(out, sort_keys=True))
    for e in errors:
        print(e, file=sys.stderr)
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main())
