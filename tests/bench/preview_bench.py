#!/usr/bin/env python3
"""What a live preview costs the server (docs/farm.md): renders a large frame of the demo scene through a
local server and one worker (classic sampler, 1 spp, so the tiles come quickly), then times
GET /v1/jobs/{id}/preview.png R times each: full size with a new exposure every time (never cached),
full size asked again (the same request), and a 640-pixel thumbnail with a new exposure every time.

usage: preview_bench.py BIN_DIR [--width 1920 --height 1080 --bucket 32] [--repeats 5]
"""
import argparse, json, os, shutil, statistics, subprocess, tempfile, time, urllib.request

from local_server import start_server


def main():
    p = argparse.ArgumentParser()
    p.add_argument("bin")
    p.add_argument("--width", type=int, default=1920)
    p.add_argument("--height", type=int, default=1080)
    p.add_argument("--bucket", type=int, default=32)
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    tmp = tempfile.mkdtemp(prefix="envgrid-preview-")
    demo = os.path.join(tmp, "demo")
    subprocess.run([os.path.join(a.bin, "envgrid-worker"), "make-demo", demo], check=True, capture_output=True)
    state = os.path.join(tmp, "state")
    server, url, _ = start_server(a.bin, state)
    worker = None
    try:
        token = open(os.path.join(state, "admin.token")).read().strip()
        worker = subprocess.Popen([os.path.join(a.bin, "envgrid-worker"), "work", "--server", url, "--token-file",
                                   os.path.join(state, "worker.token"), "--cache-dir", os.path.join(tmp, "cache")],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        subprocess.run([os.path.join(a.bin, "envgrid-server"), "submit", "--server", url, "--token-file",
                        os.path.join(state, "admin.token"), os.path.join(demo, "room.gltf"), "--env",
                        os.path.join(demo, "sky.exr"), "-o", os.path.join(tmp, "frame.exr"), "--width", str(a.width),
                        "--height", str(a.height), "--bucket", str(a.bucket), "--spp", "1", "--max-depth", "1",
                        "--sampler", "classic", "-q"], check=True, capture_output=True)

        def get(path):
            req = urllib.request.Request(url + path, headers={"Authorization": "Bearer " + token})
            with urllib.request.urlopen(req, timeout=120) as r:
                return r.read()

        job = json.loads(get("/v1/jobs"))["jobs"][-1]
        print("job %s: %s, %dx%d, %d tiles" % (job["id"], job["state"], a.width, a.height, job["tiles_total"]))

        def timed(query):
            samples, size = [], 0
            for k in range(a.repeats):
                t = time.perf_counter()
                size = len(get("/v1/jobs/%s/preview.png%s" % (job["id"], query.replace("EXP", str(0.01 * (k + 1))))))
                samples.append(1000 * (time.perf_counter() - t))
            return "median %7.1f ms   max %7.1f ms   %d bytes" % (statistics.median(samples), max(samples), size)

        for name, query in (("full size, a new exposure each", "?exposure=EXP"), ("full size, asked again", ""),
                            ("width=640, a new exposure each", "?width=640&exposure=EXP")):
            print("%-34s %s" % (name, timed(query)))
    finally:
        if worker:
            worker.terminate()
            worker.wait(timeout=30)
        server.terminate()
        server.wait(timeout=30)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
