#!/usr/bin/env python3
"""200 TCP clients on `deskrange live --serve-tcp` (docs/benchmarks.md, issue #28 §2).

Runs the same 30 fps live replay alone and with CLIENTS loopback clients connected (every tenth
one never reads), alternating ROUNDS times, and prints each run's latency p50 / p95 (decode to the
last output, as `live` reports it), frames processed and clients dropped. The readers live in this
one process (a selector over their sockets) and check that every line they get is a frame after
the one before.

    python3 tools/bench-tcp-clients.py [--bin target/release/deskrange] [--clients 200]
        [--rounds 2] [--frames 300]
"""

import argparse
import json
import re
import selectors
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def live_command(binary, frames):
    demo = ROOT / "assets/demo"
    return [
        binary, "live", "--replay", str(demo), "--replay-fps", "30",
        "--profile", str(demo / "profile.toml"), "--backend", "workspace", "--no-hands",
        "--background", str(demo / "background/empty.png"), "--serve-tcp", "0",
        "--frames", str(frames), "--output", "/dev/null",
    ]


class Readers:
    """Every socket read by one selector thread; each line's frame must exceed the last."""

    def __init__(self):
        self.sel = selectors.DefaultSelector()
        self.lines = {}
        self.last = {}
        self.out_of_order = 0
        self.stop = False
        self.thread = threading.Thread(target=self.run, daemon=True)

    def add(self, s):
        s.setblocking(False)
        self.sel.register(s, selectors.EVENT_READ, bytearray())
        self.lines[s.fileno()] = 0

    def run(self):
        while not self.stop and self.sel.get_map():
            for key, _ in self.sel.select(timeout=0.2):
                s, buf = key.fileobj, key.data
                try:
                    chunk = s.recv(65536)
                except BlockingIOError:
                    continue
                except OSError:
                    chunk = b""
                if not chunk:
                    self.sel.unregister(s)
                    continue
                buf.extend(chunk)
                while (i := buf.find(b"\n")) >= 0:
                    frame = json.loads(buf[:i])["frame"]
                    del buf[: i + 1]
                    fd = s.fileno()
                    if fd in self.last and frame <= self.last[fd]:
                        self.out_of_order += 1
                    self.last[fd] = frame
                    self.lines[fd] += 1


def run_once(binary, frames, clients):
    proc = subprocess.Popen(live_command(binary, frames), stderr=subprocess.PIPE, text=True)
    address = None
    log = []
    for line in proc.stderr:
        log.append(line)
        m = re.search(r"serving results on tcp://(\S+)", line)
        if m:
            address = m.group(1)
            break
    if address is None:
        sys.exit("live did not announce its server:\n" + "".join(log))
    host, port = address.rsplit(":", 1)
    readers, idle = Readers(), []
    for i in range(clients):
        s = socket.create_connection((host, int(port)))
        if i % 10 == 0:
            idle.append(s)
        else:
            readers.add(s)
    readers.thread.start()
    log.extend(proc.stderr)
    proc.wait()
    time.sleep(0.5)
    readers.stop = True
    readers.thread.join()
    text = "".join(log)
    m = re.search(r"p50 ([\d.]+) ms, p95 ([\d.]+) ms over (\d+) frames", text)
    dropped = re.search(r"(\d+) slow or closed clients dropped", text)
    if proc.returncode != 0 or not m:
        sys.exit(f"live failed (rc {proc.returncode}):\n{text}")
    counts = sorted(readers.lines.values())
    return {
        "p50": float(m.group(1)), "p95": float(m.group(2)), "frames": int(m.group(3)),
        "dropped": int(dropped.group(1)) if dropped else None,
        "reader_lines": (counts[0], counts[-1]) if counts else None,
        "out_of_order": readers.out_of_order,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=str(ROOT / "target/release/deskrange"))
    ap.add_argument("--clients", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--frames", type=int, default=300)
    a = ap.parse_args()
    print("| run | latency p50 / p95 | frames | clients dropped | lines per reader (min-max) | out of order |")
    print("|---|---|---|---|---|---|")
    for r in range(a.rounds):
        for clients in (0, a.clients):
            res = run_once(a.bin, a.frames, clients)
            name = "no client" if clients == 0 else f"{clients} clients, {clients // 10} never reading"
            lines = "-" if res["reader_lines"] is None else "%d-%d" % res["reader_lines"]
            print(f"| {name} (round {r + 1}) | {res['p50']:.1f} / {res['p95']:.1f} ms | {res['frames']} "
                  f"| {res['dropped']} | {lines} | {res['out_of_order']} |", flush=True)


if __name__ == "__main__":
    main()
