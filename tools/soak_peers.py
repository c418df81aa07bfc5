"""The soak's peers (tools/soak-cell.sh): a Zenoh router that also counts what the cell publishes,
or a TCP client of `--serve-tcp` that reads every results line and checks the frames come in order.

  soak_peers.py router ENDPOINT OUT.jsonl      (eclipse-zenoh; a session in router mode, as zenohd)
  soak_peers.py tcp HOST:PORT OUT.jsonl        (standard library only)

Each writes one JSON line a minute (and one when it is ended by SIGTERM): what it received so far.
"""
import json
import signal
import socket
import sys
import threading
import time

stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())


def write(out, row):
    with open(out, "a") as f:
        f.write(json.dumps(row) + "\n")


def router(endpoint, out):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    counts = {}
    lock = threading.Lock()

    def on_sample(sample):
        key = str(sample.key_expr)
        topic = key.split("/")[1] if "/" in key else key
        with lock:
            counts[topic] = counts.get(topic, 0) + 1

    sub = session.declare_subscriber("**", on_sample)
    print("ready", flush=True)
    started = time.time()
    while not stop.wait(60):
        with lock:
            write(out, {"t_s": round(time.time() - started), "samples": dict(counts)})
    with lock:
        write(out, {"t_s": round(time.time() - started), "samples": dict(counts), "end": True})
    sub.undeclare()
    session.close()


def tcp(address, out):
    host, port = address.rsplit(":", 1)
    for _ in range(300):
        try:
            sock = socket.create_connection((host, int(port)))
            break
        except OSError:
            time.sleep(0.1)
    else:
        sys.exit(f"{address}: could not connect")
    sock.settimeout(1.0)
    print("ready", flush=True)
    started = time.time()
    lines = 0
    last_frame = -1
    out_of_order = 0
    bad = 0
    buf = b""
    next_report = started + 60
    while not stop.is_set():
        try:
            chunk = sock.recv(1 << 16)
        except socket.timeout:
            chunk = None
        if chunk == b"":
            write(out, {"t_s": round(time.time() - started), "closed_by_server": True})
            break
        if chunk:
            buf += chunk
            *complete, buf = buf.split(b"\n")
            for line in complete:
                try:
                    frame = json.loads(line)["frame"]
                except (ValueError, KeyError):
                    bad += 1
                    continue
                lines += 1
                if frame < last_frame:
                    out_of_order += 1
                last_frame = frame
        if time.time() >= next_report:
            next_report += 60
            write(out, {"t_s": round(time.time() - started), "lines": lines, "last_frame": last_frame,
                        "out_of_order": out_of_order, "bad": bad})
    write(out, {"t_s": round(time.time() - started), "lines": lines, "last_frame": last_frame,
                "out_of_order": out_of_order, "bad": bad, "end": True})


if __name__ == "__main__":
    {"router": router, "tcp": tcp}[sys.argv[1]](sys.argv[2], sys.argv[3])
