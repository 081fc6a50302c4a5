"""Decode a live lockstep run's messages with the eclipse-zenoh and cbor2 packages.

Usage: decode_live.py SKEIN_NODE SCENARIO OUT_DIR

Starts `skein-node launch SCENARIO --out OUT_DIR --base-port B` (B: the first of
enough free consecutive loopback ports), joins
its mesh as one more Zenoh peer (connected to every node, multicast scouting
off), decodes every agent state message by the layout of docs/network.md, and
checks, once the run has ended, that each step-end state and output sample it
heard at an output time equals the row of trajectory.csv there to the last bit.
"""

import csv
import random
import socket
import subprocess
import sys
import time

import cbor2
import zenoh

STAGES = range(0, 8)
END, SAMPLE = 4, 5


def free_base(count: int) -> int:
    """The first of `count` consecutive loopback TCP ports that are free now,
    below the kernel's ephemeral range (where the nodes' own outgoing
    connections take their source ports)."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            low = int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        low = 32768
    for _ in range(200):
        base = random.randrange(20000, max(low, 20000 + count + 1) - count)
        socks = []
        try:
            for p in range(base, base + count):
                s = socket.socket()
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port range")


def main() -> int:
    exe, scenario, out = sys.argv[1], sys.argv[2], sys.argv[3]
    with open(scenario) as f:
        text = f.read()
    count = int(text.split("count = ")[1].split()[0]) if "count = " in text else text.count("[[agents]]")
    name = text.split('name = "')[1].split('"')[0]
    base = free_base(count + 1)
    run = subprocess.Popen([exe, "launch", scenario, "--lockstep", "--out", out, "--quiet",
                            "--base-port", str(base)])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    endpoints = [f"tcp/127.0.0.1:{base + k}" for k in range(count + 1)]
    conf.insert_json5("connect/endpoints", str(endpoints).replace("'", '"'))
    heard = {}  # (id, t) -> (x, v) of step-end states and output samples
    decoded = 0
    with zenoh.open(conf) as session:
        sub = session.declare_subscriber(f"skein/{name}/agent/*/state")
        while True:
            sample = sub.try_recv()
            if sample is None:
                if run.poll() is not None:
                    break
                time.sleep(0.001)
                continue
            key = str(sample.key_expr)
            m = cbor2.loads(bytes(sample.payload.to_bytes()))
            assert m["version"] == 1, m
            assert key == f"skein/{name}/agent/{m['id']}/state", (key, m)
            assert 1 <= m["id"] <= count, m
            assert m["stage"] in STAGES, m
            assert m["role"] in ("aa", "follower", "failed"), m
            assert len(m["x"]) == 2 and len(m["v"]) == 2, m
            assert isinstance(m["t"], float) and m["alliance"] >= 1, m
            decoded += 1
            if m["stage"] in (END, SAMPLE):
                heard[(m["id"], m["t"])] = (m["x"], m["v"])
    assert run.returncode == 0, f"launch exited with {run.returncode}"
    assert decoded > 100, f"only {decoded} messages decoded"
    rows = {}
    with open(f"{out}/trajectory.csv") as f:
        for r in csv.DictReader(f):
            if r["id"] != "0":
                rows[(int(r["id"]), float(r["t"]))] = ([float(r["x"]), float(r["y"])], [float(r["vx"]), float(r["vy"])])
    matched = 0
    for (i, t), state in heard.items():
        if (i, t) in rows:
            assert rows[(i, t)] == (state[0], state[1]), (i, t, rows[(i, t)], state)
            matched += 1
    assert matched > 100, f"only {matched} step-end states at output times"
    print(f"decoded {decoded} messages; {matched} step-end states equal trajectory.csv rows bit for bit")
    return 0


if __name__ == "__main__":
    sys.exit(main())
