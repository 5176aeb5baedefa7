#!/usr/bin/env python3
"""How fast the dashboard loads with many jobs in the store (issue 13's target: under 200 ms with 1,000).

Starts a server, submits N small jobs of the demo scene (no workers: they stay queued, the heaviest
kind of row), then times, R times each, what the page needs before it can draw: the page and its two
files, GET /v1/jobs and GET /v1/workers (the polling fallback's pair), and the first event of
GET /v1/events (what the live page gets); median and max in ms. Then follows the event stream for
--stream-seconds while one job a second is canceled (a farm where something changes every second)
and reports the bytes a browser is sent.

usage: dashboard_bench.py BIN_DIR [--jobs N] [--repeats R] [--stream-seconds S]
"""
import argparse, json, os, statistics, subprocess, sys, tempfile, time, urllib.request

from local_server import start_server


def main():
    p = argparse.ArgumentParser()
    p.add_argument("bin")
    p.add_argument("--jobs", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--stream-seconds", type=int, default=10)
    a = p.parse_args()
    tmp = tempfile.mkdtemp(prefix="envgrid-dash-")
    subprocess.run([os.path.join(a.bin, "envgrid-worker"), "make-demo", os.path.join(tmp, "demo")], check=True,
                   capture_output=True)
    server, url, _ = start_server(a.bin, os.path.join(tmp, "state"))
    try:
        token = open(os.path.join(tmp, "state", "admin.token")).read().strip()

        def call(method, path, body=None, raw=False):
            req = urllib.request.Request(url + path, data=body, method=method)
            req.add_header("Authorization", "Bearer " + token)
            if body is not None and not raw:
                req.add_header("Content-Type", "application/json")
            with urllib.request.urlopen(req, timeout=120) as r:
                return r.read()

        import hashlib
        files = {}
        for name in ("room.gltf", "room.bin", "sky.exr"):
            data = open(os.path.join(tmp, "demo", name), "rb").read()
            d = hashlib.sha256(data).hexdigest()
            call("PUT", "/v1/assets/" + d, data, raw=True)
            files[name] = d
        job = {"scene": {"main": "room.gltf", "files": {"room.gltf": files["room.gltf"], "room.bin": files["room.bin"]}},
               "env": files["sky.exr"], "width": 64, "height": 48, "spp": 4, "bucket": 16}
        t0 = time.time()
        ids = []
        for i in range(a.jobs):
            job["seed"] = i
            ids.append(json.loads(call("POST", "/v1/jobs", json.dumps(job).encode()))["id"])
        print("submitted %d jobs in %.1f s" % (a.jobs, time.time() - t0))

        def timed(fn):
            samples = []
            for _ in range(a.repeats):
                t = time.perf_counter()
                fn()
                samples.append(1000 * (time.perf_counter() - t))
            return statistics.median(samples), max(samples)

        def page():
            for path in ("/", "/dashboard/app.js", "/dashboard/style.css"):
                call("GET", path)

        def lists():
            call("GET", "/v1/jobs")
            call("GET", "/v1/workers")

        def first_event():
            req = urllib.request.Request(url + "/v1/events?max_seconds=1")
            req.add_header("Authorization", "Bearer " + token)
            with urllib.request.urlopen(req, timeout=120) as r:
                while not r.readline().startswith(b"data: "):
                    pass

        size = len(call("GET", "/v1/jobs"))
        print("GET /v1/jobs: %d bytes for %d jobs" % (size, a.jobs))
        for name, fn in (("page + app.js + style.css", page), ("GET /v1/jobs + GET /v1/workers", lists),
                         ("first event of GET /v1/events", first_event)):
            median, worst = timed(fn)
            print("%-32s median %7.1f ms   max %7.1f ms   (%d runs)" % (name, median, worst, a.repeats))

        import threading
        stop = threading.Event()

        def cancel_one_a_second():
            for job_id in ids:
                if stop.wait(1.0):
                    return
                call("POST", "/v1/jobs/%s/cancel" % job_id)

        canceler = threading.Thread(target=cancel_one_a_second)
        canceler.start()
        req = urllib.request.Request(url + "/v1/events?max_seconds=%d" % a.stream_seconds)
        req.add_header("Authorization", "Bearer " + token)
        events, first, total = 0, 0, 0
        with urllib.request.urlopen(req, timeout=120) as r:
            for line in r:
                total += len(line)
                if line.startswith(b"data: "):
                    events += 1
                    first = first or total
        stop.set()
        canceler.join()
        print("GET /v1/events for %d s, a job canceled each second: %d bytes (first event %d), %d data events"
              % (a.stream_seconds, total, first, events))
    finally:
        server.terminate()
        server.wait(timeout=30)


if __name__ == "__main__":
    main()
