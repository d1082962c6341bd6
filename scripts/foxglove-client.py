#!/usr/bin/env python3
"""A Foxglove WebSocket client (the protocol Foxglove's app speaks), to check a live view from
outside our code: connects to URL, subscribes to TOPICs as the server advertises them, and
prints one JSON object with the first message of each (decoded), once every topic has one or
after TIMEOUT seconds. With --stay it stays connected until TIMEOUT and counts every message (a
client watching the whole time, for a benchmark).

    pip install websockets==17.4
    scripts/foxglove-client.py ws://127.0.0.1:8765 /pose /signals [--timeout 30] [--stay]
"""
import asyncio
import json
import struct
import sys

import websockets


async def main(url, topics, timeout, stay):
    got, counts = {}, {}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
        subscriptions = {}
        server = None

        async def loop():
            nonlocal server
            while stay or len(got) < len(topics):
                msg = await ws.recv()
                if isinstance(msg, str):
                    m = json.loads(msg)
                    if m.get("op") == "serverInfo":
                        server = m.get("name")
                    if m.get("op") == "advertise":
                        subs = []
                        for c in m["channels"]:
                            if c["topic"] in topics and c["topic"] not in subscriptions.values():
                                sid = len(subscriptions) + 1
                                subscriptions[sid] = c["topic"]
                                subs.append({"id": sid, "channelId": c["id"]})
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif msg and msg[0] == 1:  # message data: opcode, subscription id, log time, payload
                    sid, log_time = struct.unpack_from("<IQ", msg, 1)
                    topic = subscriptions.get(sid)
                    counts[topic] = counts.get(topic, 0) + 1
                    if topic and topic not in got:
                        got[topic] = {"log_time": log_time, "message": json.loads(msg[13:])}

        try:
            await asyncio.wait_for(loop(), timeout)
        except asyncio.TimeoutError:
            pass
    return {"server": server, "received": got, "counts": counts}


if __name__ == "__main__":
    args = sys.argv[1:]
    timeout, stay = 30.0, "--stay" in args
    args = [a for a in args if a != "--stay"]
    if "--timeout" in args:
        i = args.index("--timeout")
        timeout = float(args[i + 1])
        del args[i : i + 2]
    url, topics = args[0], args[1:]
    print(json.dumps(asyncio.run(main(url, topics, timeout, stay))))
