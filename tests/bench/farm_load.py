#!/usr/bin/env python3
"""Simulated workers against one server (issue 25 item 4): N threads on loopback that speak the worker
protocol (register, lease, heartbeat, PUT the result, complete) without rendering: each leased tile
"renders" for --render-seconds (uniform in [0.5, 1.5] x), heartbeats as the real worker does (every
min(10, lease / 3) s), and uploads a valid tile result of the task's real size (proto/tile_result.md).
One job of --tiles tiles (classic sampler, brute GI: tile tasks only) is submitted; when every tile is
in, the server assembles the frame. Prints per N: lease / heartbeat / complete latency (median, p99),
tiles accepted per second, the server's CPU share and peak RSS, its disk writes, the assembly time, and
checks that no tile was leased to two workers at once and that every tile is done once.

The simulated workers run on the same machine as the server (on the 2-core test machine they take
CPU from it): read the numbers as a lower bound of what the server holds.

Usage: farm_load.py BIN_DIR [--workers 100,500,1000] [--tiles 2000] [--bucket 32] [--render-seconds 2]
       [--seconds 120]"""
import argparse, hashlib, http.client, json, os, random, shutil, statistics, struct, subprocess, sys, tempfile, \
    threading, time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from local_server import start_server  # noqa: E402


def proc_stat(pid):
    """(cpu seconds, rss MB, bytes written) of a process."""
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    cpu = (int(fields[11]) + int(fields[12])) / ticks
    rss = 0.0
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1]) / 1024.0
    written = 0
    with open("/proc/%d/io" % pid) as f:
        for line in f:
            if line.startswith("write_bytes:"):
                written = int(line.split()[1])
    return cpu, rss, written


class Client:
    """One HTTP request per connection, as the server closes them (keep-alive off)."""

    def __init__(self, port, token):
        self.port, self.token = port, token

    def call(self, method, path, body=None, content_type="application/json"):
        data = body if isinstance(body, (bytes, type(None))) else json.dumps(body).encode()
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        try:
            headers = {"Authorization": "Bearer " + self.token}
            if data is not None:
                headers["Content-Type"] = content_type
            start = time.monotonic()
            try:
                conn.request(method, path, body=data, headers=headers)
                r = conn.getresponse()
                raw = r.read()
            except OSError:  # refused or reset: status 0, counted; the caller retries as a worker does
                return 0, b"", time.monotonic() - start
            return r.status, raw, time.monotonic() - start
        finally:
            conn.close()


def tile_result(task):
    """A valid tile result for the task's rect (constant grey, every pixel spp samples)."""
    rect, job = task["rect"], task["job"]
    x0, y0, x1, y1 = rect["x0"], rect["y0"], rect["x1"], rect["y1"]
    p = (x1 - x0) * (y1 - y0)
    header = bytearray(64)
    header[0:8] = b"ENVGTILE"
    struct.pack_into("<II4i4IQ", header, 8, 2, 64, x0, y0, x1, y1, job["width"], job["height"], job["spp"], 8,
                     job.get("seed", 0))
    return (bytes(header) + struct.pack("<4f", 0.5, 0.5, 0.5, 1.0) * p + struct.pack("<f", job["spp"]) * p +
            struct.pack("<3f", 0.01, 0.01, 0.01) * p)


class Stats:
    def __init__(self):
        self.lock = threading.Lock()
        self.latency = {"register": [], "lease": [], "heartbeat": [], "upload": [], "complete": []}
        self.errors = {}
        self.leased = {}  # task id -> times leased while another lease of it was live
        self.live = {}  # task id -> when its live lease was taken
        self.doubled = 0
        self.completed = 0
        self.first, self.last = None, None

    def add(self, op, seconds, status):
        with self.lock:
            self.latency[op].append(seconds)
            if status >= 400 or status == 0:
                self.errors["%s %d" % (op, status)] = self.errors.get("%s %d" % (op, status), 0) + 1


def worker_loop(client, name, stats, stop, render_seconds):
    for _ in range(20):
        status, raw, seconds = client.call("POST", "/v1/workers/register", {"name": name, "threads": 1})
        stats.add("register", seconds, status)
        if status == 200:
            break
        time.sleep(0.5)
    else:
        return
    wid = json.loads(raw)["worker_id"]
    idle = 0.5
    while not stop.is_set():
        status, raw, seconds = client.call("POST", "/v1/workers/%s/lease" % wid, {})
        stats.add("lease", seconds, status)
        if status == 204:
            time.sleep(idle)
            idle = min(idle * 1.5, 2.0)
            continue
        if status != 200:
            time.sleep(1)
            continue
        idle = 0.5
        task = json.loads(raw)
        tid = task["task_id"]
        with stats.lock:
            now = time.monotonic()
            if tid in stats.live and now - stats.live[tid] < task["lease_seconds"]:
                stats.doubled += 1
            stats.live[tid] = now
        body = {"worker_id": wid, "lease_id": task["lease_id"]}
        every = max(0.5, min(10.0, task["lease_seconds"] / 3))
        end = time.monotonic() + render_seconds * random.uniform(0.5, 1.5)
        result = tile_result(task)
        while not stop.is_set() and time.monotonic() < end:
            time.sleep(min(every, max(0.0, end - time.monotonic())))
            if time.monotonic() < end:
                status, _, seconds = client.call("POST", "/v1/tasks/%s/heartbeat" % tid, dict(body, progress=0.5))
                stats.add("heartbeat", seconds, status)
        digest = hashlib.sha256(result).hexdigest()
        for _ in range(10):  # finished work is retried, as the real worker retries it
            status, _, seconds = client.call("PUT", "/v1/assets/" + digest, result, "application/octet-stream")
            stats.add("upload", seconds, status)
            if status in (200, 201):
                break
            time.sleep(0.5)
        for _ in range(10):
            status, _, seconds = client.call("POST", "/v1/tasks/%s/complete" % tid,
                                             dict(body, result=digest, seconds=1.0, samples=1))
            stats.add("complete", seconds, status)
            if status != 0 and status < 500:
                break
            time.sleep(0.5)
        with stats.lock:
            stats.live.pop(tid, None)
            if status == 200:
                stats.completed += 1
                now = time.monotonic()
                stats.first = stats.first or now
                stats.last = now


def percentile(values, q):
    if not values:
        return float("nan")
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))]


def measure(args, workers, root):
    state = os.path.join(root, "state-%d" % workers)
    server, url, port = start_server(args.bin_dir, state, extra=["--lease-seconds", "60"],
                                     log=os.path.join(root, "server-%d.log" % workers))
    admin = Client(port, open(os.path.join(state, "admin.token")).read().strip())
    worker = Client(port, open(os.path.join(state, "worker.token")).read().strip())
    scene_dir = os.path.join(root, "scene")
    if not os.path.exists(scene_dir):
        subprocess.run([os.path.join(args.bin_dir, "envgrid-worker"), "make-demo", scene_dir], check=True,
                       stdout=subprocess.DEVNULL)

    def upload(path):
        data = open(path, "rb").read()
        d = hashlib.sha256(data).hexdigest()
        admin.call("PUT", "/v1/assets/" + d, data, "application/octet-stream")
        return d

    files = {n: upload(os.path.join(scene_dir, n)) for n in ("room.gltf", "room.bin")}
    env = upload(os.path.join(scene_dir, "sky.exr"))
    side = int(round(args.tiles ** 0.5))
    request = {"scene": {"main": "room.gltf", "files": files}, "env": env, "width": side * args.bucket,
               "height": (args.tiles + side - 1) // side * args.bucket, "bucket": args.bucket, "spp": 1,
               "sampler": "classic", "gi": "brute"}
    stats, stop = Stats(), threading.Event()
    threads = [threading.Thread(target=worker_loop, args=(worker, "sim%d" % i, stats, stop, args.render_seconds),
                                daemon=True) for i in range(workers)]
    for t in threads:
        t.start()
    cpu0, _, written0 = proc_stat(server.pid)
    own0 = sum(os.times()[:2])
    start = time.monotonic()
    status, raw, _ = admin.call("POST", "/v1/jobs", request)
    assert status == 201, raw
    job_id = json.loads(raw)["id"]
    peak, job = 0.0, None
    while time.monotonic() - start < args.seconds:
        time.sleep(0.5)
        peak = max(peak, proc_stat(server.pid)[1])
        status, raw, _ = admin.call("GET", "/v1/jobs/" + job_id)
        job = json.loads(raw) if status == 200 else job
        if job and job["state"] in ("completed", "failed", "canceled"):
            break
    wall = time.monotonic() - start
    cpu1, rss, written1 = proc_stat(server.pid)
    own = 100 * (sum(os.times()[:2]) - own0) / wall
    stop.set()
    for t in threads:
        t.join(timeout=70)
    server.terminate()
    server.wait()
    log = open(os.path.join(root, "server-%d.log" % workers)).read()
    tiles_total = job["tiles_total"] if job else 0
    assembled = None
    for line in log.splitlines():
        if "frame assembly took" in line and "seconds=" in line:
            assembled = line.split("seconds=")[1].split()[0]
    l = stats.latency
    span = (stats.last - stats.first) if stats.first and stats.last and stats.last > stats.first else float("nan")
    print("%5d workers: %s after %.1f s, %d of %d tiles done (%d completions), %.1f tiles/s; "
          "lease median %.1f ms p99 %.1f ms (%d), heartbeat median %.1f ms p99 %.1f ms (%d), "
          "upload median %.1f ms p99 %.1f ms, complete median %.1f ms p99 %.1f ms; server CPU %.0f %% of one core, "
          "peak RSS %.0f MB, %.1f MB/s written (the simulated workers: CPU %.0f %%); leased twice at once %d; "
          "nondeterminism %d; errors %s" %
          (workers, job["state"] if job else "?", wall, job["tiles_done"] if job else 0, tiles_total, stats.completed,
           (stats.completed - 1) / span if span == span and span > 0 else float("nan"),
           1e3 * statistics.median(l["lease"]) if l["lease"] else float("nan"), 1e3 * percentile(l["lease"], 0.99),
           len(l["lease"]), 1e3 * statistics.median(l["heartbeat"]) if l["heartbeat"] else float("nan"),
           1e3 * percentile(l["heartbeat"], 0.99), len(l["heartbeat"]),
           1e3 * statistics.median(l["upload"]) if l["upload"] else float("nan"), 1e3 * percentile(l["upload"], 0.99),
           1e3 * statistics.median(l["complete"]) if l["complete"] else float("nan"),
           1e3 * percentile(l["complete"], 0.99), 100 * (cpu1 - cpu0) / wall, peak, (written1 - written0) / wall / 1e6,
           own, stats.doubled, log.count("nondeterminism"), stats.errors or "none"))
    if assembled:
        print("      assembly of the %d-tile frame: %s s" % (tiles_total, assembled))
    sys.stdout.flush()
    return job


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("bin_dir")
    ap.add_argument("--workers", default="100,500,1000")
    ap.add_argument("--tiles", type=int, default=2000)
    ap.add_argument("--bucket", type=int, default=32)
    ap.add_argument("--render-seconds", type=float, default=2.0)
    ap.add_argument("--seconds", type=float, default=120.0, help="Give up on a run after this long")
    args = ap.parse_args()
    threading.stack_size(256 * 1024)
    root = tempfile.mkdtemp(prefix="envgrid-load-")
    try:
        for n in [int(x) for x in args.workers.split(",")]:
            measure(args, n, root)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
