#!/usr/bin/env python3
"""Damages a recording one way at a time and runs `gaitctl replay COPY --verify` on each copy:
one bit flipped per copy (bit `offset mod 8`) over the first 100 bytes, each chunk's and each
attachment's first 100, and the whole summary and footer; all 8 bits of each of the last 300
bytes; 300 random offsets; then the file cut at each record's first byte (and 1 before, 1, 5,
9, 10 after), 200 random offsets, the first 20 and the last 60 bytes. Prints one JSON object:
per sweep, the copies, how many verify refused (exit status 1), and how many it called cut.
The figures in docs/RESULTS.md, "Recordings that check themselves (issue 27)".

    gaitctl experiment walk --increments 1 --babble-periods 4 --track-periods 2 --record w.mcap
    scripts/recording-sweep.py target/release/gaitctl w.mcap
"""
import json
import random
import struct
import subprocess
import sys
import tempfile
from pathlib import Path


def records(b):
    """(opcode, offset, length with header) of each top-level record."""
    out, at = [], 8
    while at + 9 <= len(b) - 8:
        length = struct.unpack("<Q", b[at + 1:at + 9])[0]
        out.append((b[at], at, 9 + length))
        at += 9 + length
    return out


def verify(gaitctl, copy):
    r = subprocess.run([gaitctl, "replay", str(copy), "--verify"], capture_output=True, text=True)
    return r.returncode, r.stdout + r.stderr


def flips(gaitctl, src, copy, offsets_bits):
    out = {"copies": 0, "refused": 0, "called_cut": 0, "passed_at": []}
    for at, bit in offsets_bits:
        b = bytearray(src)
        b[at] ^= 1 << bit
        copy.write_bytes(b)
        status, text = verify(gaitctl, copy)
        out["copies"] += 1
        out["refused"] += status == 1
        out["called_cut"] += " cut " in text
        if status == 0:
            out["passed_at"].append(at)
    return out


def cuts(gaitctl, src, copy, offsets):
    out = {"copies": 0, "passed_said_cut": 0, "no_replay_log": 0, "other": []}
    for at in offsets:
        copy.write_bytes(src[:at])
        status, text = verify(gaitctl, copy)
        out["copies"] += 1
        if status == 0 and "cut" in text:
            out["passed_said_cut"] += 1
        elif status != 0 and "no replay log" in text:
            out["no_replay_log"] += 1
        else:
            out["other"].append(at)
    return out


def main(gaitctl, path):
    src = Path(path).read_bytes()
    n = len(src)
    recs = records(src)
    data_end = next(at for op, at, _ in recs if op == 0x0F)
    starts = set(range(100)) | set(range(data_end, n))
    for op, at, length in recs:
        if op in (0x06, 0x09):  # chunks and attachments
            starts |= set(range(at, min(at + 100, at + length)))
    rng = random.Random(1)
    cut_at = set(rng.sample(range(n), 200)) | set(range(20)) | set(range(n - 60, n))
    for _, at, _ in recs:
        cut_at |= {at - 1, at, at + 1, at + 5, at + 9, at + 10}
    with tempfile.TemporaryDirectory() as d:
        copy = Path(d) / "copy.mcap"
        print(json.dumps({
            "bytes": n,
            "one_bit_per_byte": flips(gaitctl, src, copy, [(at, at % 8) for at in sorted(starts)]),
            "every_bit_of_the_last_300": flips(
                gaitctl, src, copy, [(at, bit) for at in range(n - 300, n) for bit in range(8)]),
            "random_300": flips(
                gaitctl, src, copy, [(at, at % 8) for at in sorted(random.Random(1).sample(range(n), 300))]),
            "cuts": cuts(gaitctl, src, copy, sorted(x for x in cut_at if 0 <= x < n)),
        }, indent=1))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: recording-sweep.py GAITCTL FILE.mcap")
    main(sys.argv[1], sys.argv[2])
