#!/usr/bin/env python3
"""What the 10 ms loop costs a robot's computer: per loop process (clock, HAL, pose reader, aic)
of a realtime stack at 100 Hz, its CPU time and context switches per tick (/proc schedstat and
status, over --seconds) and its system
calls per tick (strace -c, over --strace-seconds, one process at a time), for one or more
gaitctl binaries, alternating in rounds within one run so that they are compared on the same
machine at the same time.

    scripts/loop-cost.py [--seconds 10] [--strace-seconds 5] [--rounds 2] [--pin CPU] BIN [BIN ...]

A BIN may carry a fault drill to set once its stack runs, after `::`, e.g.
`target/release/gaitctl::paralyse --leg L2`: the same binary with and without a fault active,
compared in one run. A BIN ending in `@record` runs its stack with `--record` (the recorder
writing every frame), one ending in `@foxglove` with `--record --foxglove` and a Foxglove
WebSocket client (scripts/foxglove-client.py) subscribed to every JSON channel throughout
(`@foxglove-nice`: the client at nice 10, as a viewer that is not on the robot's computer).

Prints one table per binary (medians over the rounds), the clock's tick lateness over each run
(clock-report.json; --strace-seconds 0 leaves strace out, for lateness), and the ratio of the
last binary's CPU per tick to the first's. --pin CPU moves the loop's processes and the
simulator onto one CPU (taskset) once the stack runs, the learner staying where it was.
Needs strace (apt-get install strace); run it as the user that owns the stack.
"""
import argparse
import shlex
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time

LOOP = ["clock", "hal", "pose", "aic"]
PIN = None


def status(binary, domain):
    out = subprocess.run([binary, "status", "--json", "--domain", domain],
                         capture_output=True, text=True)
    return json.loads(out.stdout) if out.returncode == 0 else None


def pids(binary, domain):
    s = status(binary, domain)
    # Before 0.2 the clock was named `cpg`.
    return {("clock" if p["name"] == "cpg" else p["name"]): p["pid"] for p in s["processes"]}


def clock_tick(binary, domain):
    s = status(binary, domain)
    return s["tick"] if s else None


def cpu_ns(pid):
    """Time on a CPU, ns, threads included (/proc/PID/task/*/schedstat; /proc/PID/stat counts
    in 10 ms clock ticks, too coarse for ~1 % of a core)."""
    total = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/schedstat") as f:
            total += int(f.read().split()[0])
    return total


def switches(pid):
    """Context switches so far, voluntary and not, threads included (/proc/PID/task/*/status)."""
    total = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/status") as f:
            for line in f:
                if line.startswith(("voluntary_ctxt_switches:", "nonvoluntary_ctxt_switches:")):
                    total += int(line.split()[1])
    return total


def strace_calls(pid, seconds):
    with tempfile.NamedTemporaryFile("r", suffix=".strace") as out:
        p = subprocess.Popen(["strace", "-c", "-f", "-q", "-p", str(pid), "-o", out.name],
                             stderr=subprocess.DEVNULL)
        time.sleep(seconds)
        p.send_signal(signal.SIGINT)
        p.wait()
        calls = {}
        for line in out.read().splitlines():
            parts = line.split()
            if len(parts) >= 5 and parts[0][0].isdigit() and parts[-1] != "total":
                calls[parts[-1]] = int(parts[3])
        return calls


def measure(spec, seconds, strace_seconds):
    binary, _, drill = spec.partition("::")
    binary, _, mode = binary.partition("@")
    mode_nice = mode == "foxglove-nice"
    mode = "foxglove" if mode_nice else mode
    domain = f"cost-{os.getpid()}"
    state = tempfile.mkdtemp(prefix="aicgait-cost-")
    extra = []
    if mode in ("record", "foxglove"):
        extra += ["--record", os.path.join(state, "rec")]
    if mode == "foxglove":
        extra += ["--foxglove", "127.0.0.1:0"]
    up = subprocess.Popen([binary, "up", "--sim", "--clock", "realtime", "--domain", domain,
                           "--state-dir", state, *extra], stderr=subprocess.DEVNULL)
    client = None
    try:
        t0 = time.time()
        while True:
            s = status(binary, domain)
            if s and s["hal"]["state"] == "Running":
                break
            if time.time() - t0 > 60:
                sys.exit(f"{binary}: the stack did not come up")
            time.sleep(0.2)
        if drill:
            subprocess.run([binary, "fault", *shlex.split(drill), "--domain", domain],
                           check=True, capture_output=True)
        if mode == "foxglove":
            url = None
            while url is None:
                time.sleep(0.2)
                try:
                    with open(os.path.join(state, "recorder.json")) as f:
                        url = json.load(f).get("live")
                except (OSError, ValueError):
                    pass
            here = os.path.dirname(os.path.abspath(__file__))
            # The client at nice 10 where the mode says so: the Foxglove app runs on the
            # operator's computer, not on the robot's cores at the loop's priority.
            nice = ["nice", "-n", "10"] if mode_nice else []
            client = subprocess.Popen([*nice, sys.executable, os.path.join(here, "foxglove-client.py"), url,
                                       "/pose", "/tf", "/goal", "/signals", "/faults", "/log",
                                       "--stay", "--timeout", str(seconds + strace_seconds * 4 + 10)],
                                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        time.sleep(2)  # past the soft start and the first fits' warm-up
        ps = pids(binary, domain)
        if PIN is not None:
            for p in LOOP + ["sim"]:
                subprocess.run(["taskset", "-pc", str(PIN), str(ps[p])], capture_output=True)
        k0, c0, w0 = clock_tick(binary, domain), {p: cpu_ns(ps[p]) for p in LOOP}, time.time()
        s0 = {p: switches(ps[p]) for p in LOOP}
        time.sleep(seconds)
        k1, c1, w1 = clock_tick(binary, domain), {p: cpu_ns(ps[p]) for p in LOOP}, time.time()
        s1 = {p: switches(ps[p]) for p in LOOP}
        ticks = k1 - k0
        row = {}
        for p in LOOP:
            cpu_s = (c1[p] - c0[p]) / 1e9
            row[p] = {"cpu_pct": 100 * cpu_s / (w1 - w0), "cpu_us_per_tick": 1e6 * cpu_s / ticks,
                      "switches_per_tick": (s1[p] - s0[p]) / ticks}
        for p in LOOP:
            if strace_seconds <= 0:
                row[p]["syscalls_per_tick"], row[p]["top"] = float("nan"), "-"
                continue
            k0 = clock_tick(binary, domain)
            calls = strace_calls(ps[p], strace_seconds)
            k1 = clock_tick(binary, domain)
            n = max(k1 - k0, 1)
            row[p]["syscalls_per_tick"] = sum(calls.values()) / n
            top = sorted(calls.items(), key=lambda kv: -kv[1])[:5]
            row[p]["top"] = ", ".join(f"{name} {c / n:.1f}" for name, c in top)
    finally:
        subprocess.run([binary, "down", "--domain", domain], capture_output=True)
        up.wait()
        if client is not None:
            client.kill()
    with open(os.path.join(state, "clock-report.json")) as f:
        row["lateness"] = json.load(f)
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10)
    ap.add_argument("--strace-seconds", type=float, default=5)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--pin", type=int, help="pin the loop's processes and the simulator to this CPU")
    ap.add_argument("binaries", nargs="+")
    a = ap.parse_args()
    global PIN
    PIN = a.pin
    results = {b: [] for b in a.binaries}
    for r in range(a.rounds):
        for b in a.binaries:
            print(f"round {r + 1}: {b}", file=sys.stderr)
            results[b].append(measure(b, a.seconds, a.strace_seconds))
    totals = {}
    for b in a.binaries:
        print(f"\n{b} (median of {a.rounds} rounds; syscalls from the last)")
        print(f"{'process':<8} {'CPU %':>7} {'CPU µs/tick':>12} {'switches/tick':>14} {'syscalls/tick':>14}  top calls per tick")
        total, total_sw = 0.0, 0.0
        for p in LOOP:
            pct = statistics.median(r[p]["cpu_pct"] for r in results[b])
            us = statistics.median(r[p]["cpu_us_per_tick"] for r in results[b])
            sw = statistics.median(r[p]["switches_per_tick"] for r in results[b])
            sc = statistics.median(r[p]["syscalls_per_tick"] for r in results[b])
            total, total_sw = total + us, total_sw + sw
            print(f"{p:<8} {pct:>7.1f} {us:>12.1f} {sw:>14.2f} {sc:>14.1f}  {results[b][-1][p]['top']}")
        print(f"{'total':<8} {'':>7} {total:>12.1f} {total_sw:>14.2f}")
        p50 = statistics.median(r["lateness"]["lateness_us_p50"] for r in results[b])
        p99 = statistics.median(r["lateness"]["lateness_us_p99"] for r in results[b])
        print(f"tick lateness (whole run{', strace phases included' if a.strace_seconds > 0 else ''}): p50 {p50} µs, p99 {p99} µs")
        totals[b] = total
    if len(a.binaries) > 1:
        first, last = a.binaries[0], a.binaries[-1]
        print(f"\nCPU per tick, the four loop processes together: {totals[last] / totals[first]:.2f}× ({last} / {first})")


if __name__ == "__main__":
    main()
