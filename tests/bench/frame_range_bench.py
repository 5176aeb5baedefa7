#!/usr/bin/env python3
"""Times a frame-range job through a farm on this machine (docs/animation.md).

usage: frame_range_bench.py BIN_DIR SCENE ENV --frames A-B --workers N[,N...] [--threads T] -- RENDER_OPTIONS...

For each worker count: a fresh server (its own state folder, so no grid-cache hits) and N workers with T
threads each; the job is submitted with RENDER_OPTIONS and --frames; prints, per frame, the wall time
(from the previous frame's completion, the first from submission), the learning and tile compute
seconds, the learning share of the frame's compute, and whether the frame learned or reused a grid.
"""
import argparse, json, os, re, shutil, signal, subprocess, sys, tempfile, time, urllib.request

from local_server import start_server


def get(url, token):
    req = urllib.request.Request(url, headers={"Authorization": "Bearer " + token})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def run_farm(args, workers, root):
    state = os.path.join(root, "state")
    server, url, _ = start_server(args.bin, state, log=os.path.join(root, "server.log"))
    procs = []
    try:
        for w in range(workers):
            procs.append(subprocess.Popen(
                [os.path.join(args.bin, "envgrid-worker"), "work", "--server", url, "--token-file",
                 os.path.join(state, "worker.token"), "--cache-dir", os.path.join(root, "cache-%d" % w), "--name",
                 "w%d" % w, "--threads", str(args.threads)],
                stdout=open(os.path.join(root, "worker-%d.log" % w), "w"), stderr=subprocess.STDOUT))
        token = open(os.path.join(state, "admin.token")).read().strip()
        t0 = time.time()
        out = subprocess.run([os.path.join(args.bin, "envgrid-server"), "submit", "--server", url, "--token-file",
                              os.path.join(state, "admin.token"), args.scene, "--env", args.env, "-o",
                              os.path.join(root, "frame.####.exr"), "-q", "--frames", args.frames, *args.render],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        wall = time.time() - t0
        if out.returncode != 0:
            sys.exit("submit failed:\n" + out.stdout)
        job_id = re.search(r"job (job-[0-9a-f]+) submitted", out.stdout).group(1)
        job = get(url + "/v1/jobs/" + job_id, token)
        return job, wall, t0
    finally:
        for p in procs:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            p.wait(timeout=60)
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bin")
    p.add_argument("scene")
    p.add_argument("env")
    p.add_argument("--frames", required=True)
    p.add_argument("--workers", default="1,2")
    p.add_argument("--threads", type=int, default=1)
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = p.parse_args(argv[:cut])
    args.render = argv[cut + 1:]
    for workers in [int(w) for w in args.workers.split(",")]:
        root = tempfile.mkdtemp(prefix="envgrid-range-bench-")
        try:
            job, wall, submitted = run_farm(args, workers, root)
        finally:
            shutil.rmtree(root, ignore_errors=True)
        print("\n## %d worker(s) x %d thread(s): %s, %d frames, wall %.1f s (submit to last frame), "
              "%d grids learned, %d reused between frames, %d cache hits" %
              (workers, args.threads, job["state"], job["frames_total"], wall, job["grids_learned"],
               job["grids_reused"], job["grid_cache_hits"]))
        print("| frame | wall s | learn s | tiles s | learning share | grid |")
        print("|---|---|---|---|---|---|")
        previous = None
        learn_sum = tile_sum = 0.0
        for f in job["frames"]:
            done = f["finished_seconds"]
            # Frames finish in order or nearly (workers lease by frame): a frame's wall time is the time
            # since the previous one finished (the first: since submission, uploads and start-up included).
            since = done - (previous if previous is not None else submitted)
            previous = max(done, previous or done)
            learn = f["learn_seconds"] or 0.0
            tiles = f["render_seconds"]
            learn_sum += learn
            tile_sum += tiles
            grid = "learned" if f["grid"]["learned_by_frame"] == f["frame"] else \
                "reused (frame %s)" % f["grid"]["learned_by_frame"] if f["grid"]["learned_by_frame"] is not None else \
                "cache" if f["grid"]["cache_hit"] else "-"
            print("| %d | %.2f | %.2f | %.2f | %.1f %% | %s |" % (f["frame"], since, learn, tiles,
                                                                100 * learn / max(1e-9, learn + tiles), grid))
        print("| all | %.1f | %.1f | %.1f | %.1f %% | |" % (wall, learn_sum, tile_sum,
                                                         100 * learn_sum / max(1e-9, learn_sum + tile_sum)))


if __name__ == "__main__":
    main()
