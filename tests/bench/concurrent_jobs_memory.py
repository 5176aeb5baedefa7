#!/usr/bin/env python3
"""The server's resident memory under N concurrent small jobs (issue 25 item 3): a local server and W
one-thread workers on loopback, N jobs submitted at once (96x64, 8 spp, the adaptive sampler, brute GI
so every job learns), the server's RSS sampled every 50 ms until all complete; prints the peak and the
steady state. Usage: concurrent_jobs_memory.py BIN_DIR [--jobs 1,24,48] [--workers 2]"""
import argparse, json, os, shutil, subprocess, sys, tempfile, threading, time, urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from local_server import start_server  # noqa: E402


def rss_mb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return 0.0


def measure(bin_dir, jobs, workers, root):
    state = os.path.join(root, "state-%d" % jobs)
    server, url, _ = start_server(bin_dir, state, log=os.path.join(root, "server-%d.log" % jobs))
    token = os.path.join(state, "admin.token")
    procs = [subprocess.Popen([os.path.join(bin_dir, "envgrid-worker"), "work", "--server", url, "--token-file",
                               os.path.join(state, "worker.token"), "--cache-dir", os.path.join(root, "c%d-%d" % (jobs, w)),
                               "--name", "w%d" % w, "--threads", "1"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for w in range(workers)]
    scene_dir = os.path.join(root, "scene")
    if not os.path.exists(scene_dir):
        subprocess.run([os.path.join(bin_dir, "envgrid-worker"), "make-demo", scene_dir], check=True,
                       stdout=subprocess.DEVNULL)
    peak, samples, stop = [0.0], [], threading.Event()

    def sample():
        while not stop.is_set():
            r = rss_mb(server.pid)
            peak[0] = max(peak[0], r)
            samples.append(r)
            time.sleep(0.05)

    t = threading.Thread(target=sample)
    t.start()
    start = time.monotonic()
    subs = [subprocess.Popen([os.path.join(bin_dir, "envgrid-server"), "submit", "--server", url, "--token-file", token,
                              os.path.join(scene_dir, "room.gltf"), "--env", os.path.join(scene_dir, "sky.exr"),
                              "-o", os.path.join(root, "j%d-%d.exr" % (jobs, i)), "-q", "--width", "96", "--height",
                              "64", "--spp", "8", "--gi", "brute", "--seed", str(i + 1)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for i in range(jobs)]
    failed = sum(p.wait() != 0 for p in subs)
    seconds = time.monotonic() - start
    time.sleep(1)
    stop.set()
    t.join()
    after = rss_mb(server.pid)
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait()
    server.terminate()
    server.wait()
    return {"jobs": jobs, "failed": failed, "seconds": round(seconds, 1), "peak_rss_mb": round(peak[0], 1),
            "rss_after_mb": round(after, 1)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bin_dir")
    ap.add_argument("--jobs", default="1,24,48")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    root = tempfile.mkdtemp(prefix="envgrid-mem-")
    try:
        for n in [int(x) for x in a.jobs.split(",")]:
            print(json.dumps(measure(a.bin_dir, n, a.workers, root)), flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
