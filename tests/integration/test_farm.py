#!/usr/bin/env python3
"""Integration tests of the render service: real envgrid-server and envgrid-worker processes on loopback.

usage: test_farm.py BIN_DIR [unittest args]   (python3 standard library only)
"""
import hashlib, json, os, re, shutil, signal, socket, struct, subprocess, sys, tempfile, time, unittest
import urllib.error, urllib.request

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "bench"))
from local_server import free_port  # noqa: E402  (the farm benchmarks' helper)

BIN = None
REPO = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))


class Http:
    def __init__(self, url, token):
        self.url, self.token = url, token

    def call(self, method, path, body=None, token=None, content_type="application/json"):
        data = body if isinstance(body, (bytes, type(None))) else json.dumps(body).encode()
        req = urllib.request.Request(self.url + path, data=data, method=method)
        tok = self.token if token is None else token
        if tok:
            req.add_header("Authorization", "Bearer " + tok)
        if data is not None:
            req.add_header("Content-Type", content_type)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.read()

    def json(self, method, path, body=None, token=None):
        status, raw = self.call(method, path, body, token)
        return status, (json.loads(raw) if raw else None)

    def upload(self, data):
        d = hashlib.sha256(data).hexdigest()
        status, _ = self.call("PUT", "/v1/assets/" + d, data, content_type="application/octet-stream")
        assert status in (200, 201), status
        return d


class Farm:
    """A server (and optionally workers) in a temporary folder."""

    def __init__(self, root, lease_seconds=60, state=None, server_args=()):
        self.root, self.port, self.lease = root, free_port(), lease_seconds
        self.state = state or os.path.join(root, "state")
        self.server_args = list(server_args)
        self.url = "http://127.0.0.1:%d" % self.port
        self.server, self.workers, self.logs = None, [], []
        self.start_server()
        self.http = Http(self.url, open(os.path.join(self.state, "admin.token")).read().strip())
        self.worker_token = open(os.path.join(self.state, "worker.token")).read().strip()

    def start_server(self):
        log = open(os.path.join(self.root, "server-%d.log" % len(self.logs)), "w")
        self.logs.append(log.name)
        self.server = subprocess.Popen([os.path.join(BIN, "envgrid-server"), "serve", "--listen", "127.0.0.1:%d" % self.port,
                                        "--state-dir", self.state, "--lease-seconds", str(self.lease),
                                        *self.server_args],
                                       stdout=log, stderr=subprocess.STDOUT)
        for _ in range(200):
            try:
                with urllib.request.urlopen(self.url + "/healthz", timeout=1) as r:
                    if r.status == 200:
                        return
            except Exception:
                time.sleep(0.05)
        raise RuntimeError("server did not start")

    def start_worker(self, name, threads=1, url=None, extra=()):
        log = os.path.join(self.root, "worker-%s.log" % name)
        p = subprocess.Popen([os.path.join(BIN, "envgrid-worker"), "work", "--server", url or self.url, "--token-file",
                              os.path.join(self.state, "worker.token"), "--cache-dir", os.path.join(self.root, "cache-" + name),
                              "--name", name, "--threads", str(threads), *extra],
                             stdout=open(log, "w"), stderr=subprocess.STDOUT)
        self.workers.append((p, log))
        return p

    def stop(self):
        for p, _ in self.workers:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p, _ in self.workers:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        if self.server.poll() is None:
            self.server.send_signal(signal.SIGTERM)
            self.server.wait(timeout=30)

    def wait_job(self, job_id, timeout=300):
        end = time.time() + timeout
        while time.time() < end:
            status, job = self.http.json("GET", "/v1/jobs/" + job_id)
            if status == 200 and job["state"] in ("completed", "failed", "canceled"):
                return job
            time.sleep(0.2)
        raise AssertionError("job %s did not finish: %s" % (job_id, job))


def exr_string_attribute(path, name):
    """A string attribute of an OpenEXR header (name\0 "string"\0 int32 size, value), or None."""
    data = open(path, "rb").read(1 << 16)
    key = name.encode() + b"\0string\0"
    at = data.find(key)
    if at < 0:
        return None
    at += len(key)
    size = struct.unpack("<i", data[at:at + 4])[0]
    return data[at + 4:at + 4 + size].decode()


def proc_status(pid):
    """A process's /proc status fields, or None when it is gone."""
    try:
        with open("/proc/%s/status" % pid) as f:
            return {k: v.strip() for k, v in (line.split(":", 1) for line in f if ":" in line)}
    except OSError:
        return None


def alive(pid):
    """Running, not gone and not a zombie (a container's init may never reap an orphan)."""
    status = proc_status(pid)
    return status is not None and not status.get("State", "").startswith("Z")


def children_of(pid):
    """The live processes whose parent is pid."""
    return [int(e) for e in os.listdir("/proc")
            if e.isdigit() and alive(e) and (proc_status(e) or {}).get("PPid") == str(pid)]


def run(*args, check=True):
    r = subprocess.run(list(args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if check and r.returncode != 0:
        raise AssertionError("%s failed (%d):\n%s" % (args, r.returncode, r.stdout))
    return r


class FarmTest(unittest.TestCase):
    # Small frames; RENDER are the options shared by the farm job and the local reference render.
    # gi = brute: what these tests were written for (a classic job has no prepass, learning may stop
    # early); the default, gi = auto, has its own test (test_lightcache_job_bit_identical_to_local_render).
    RENDER = {"--width": "64", "--height": "48", "--spp": "8", "--max-depth": "3", "--learn-paths": "80000",
              "--bucket": "16", "--seed": "5", "--gi": "brute"}

    def render_args(self, extra):
        opts = dict(self.RENDER)
        opts.update(dict(zip(extra[::2], extra[1::2])))
        return [x for kv in opts.items() for x in kv]

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="envgrid-farm-")
        cls.scene_dir = os.path.join(cls.tmp, "scene")
        run(os.path.join(BIN, "envgrid-worker"), "make-demo", cls.scene_dir)
        cls.scene = os.path.join(cls.scene_dir, "room.gltf")
        cls.env = os.path.join(cls.scene_dir, "sky.exr")
        cls.local = {}

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def local_render(self, extra=()):
        key = tuple(extra)
        if key not in self.local:
            out = os.path.join(self.tmp, "local-%d.exr" % len(self.local))
            run(os.path.join(BIN, "envgrid-worker"), "render", self.scene, "--env", self.env, "-o", out, "-q",
                *self.render_args(list(extra)))
            self.local[key] = out
        return self.local[key]

    def submit(self, farm, out, extra=(), wait=True, scene=None, url=None, client=()):
        args = [os.path.join(BIN, "envgrid-server"), "submit", "--server", url or farm.url, *client, "--token-file",
                os.path.join(farm.state, "admin.token"), scene or self.scene, "--env", self.env, "-o", out, "-q",
                *self.render_args(list(extra))]
        if not wait:
            args.append("--no-wait")
        r = run(*args)
        return re.search(r"job (job-[0-9a-f]+) submitted", r.stdout).group(1), r.stdout

    def animated_scene(self, name="animated.gltf", edit=None):
        """The demo room with a one-second animation: the camera dollies and the ball rolls (LINEAR), so
        at FPS frames 0..FPS every frame differs and later frames hold the last pose."""
        path = os.path.join(self.scene_dir, name)
        if os.path.exists(path) and edit is None:
            return path
        scene = json.load(open(self.scene))
        camera = next(i for i, n in enumerate(scene["nodes"]) if "camera" in n)
        ball = next(i for i, n in enumerate(scene["nodes"]) if n.get("name") == "ball")
        cam_t, ball_t = scene["nodes"][camera]["translation"], scene["nodes"][ball]["translation"]
        times = [0.0, 1.0]
        cam_values = cam_t + [cam_t[0] + 0.5, cam_t[1] - 0.2, cam_t[2] - 0.6]
        ball_values = ball_t + [ball_t[0] + 0.8, ball_t[1], ball_t[2] - 0.4]
        blob = struct.pack("<2f", *times) + struct.pack("<6f", *cam_values) + struct.pack("<6f", *ball_values)
        import base64
        buffer = len(scene["buffers"])
        scene["buffers"].append({"byteLength": len(blob),
                                 "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()})
        views = len(scene["bufferViews"])
        scene["bufferViews"] += [{"buffer": buffer, "byteOffset": 0, "byteLength": 8},
                                 {"buffer": buffer, "byteOffset": 8, "byteLength": 24},
                                 {"buffer": buffer, "byteOffset": 32, "byteLength": 24}]
        acc = len(scene["accessors"])
        scene["accessors"] += [{"bufferView": views, "componentType": 5126, "count": 2, "type": "SCALAR",
                                "min": [0.0], "max": [1.0]},
                               {"bufferView": views + 1, "componentType": 5126, "count": 2, "type": "VEC3"},
                               {"bufferView": views + 2, "componentType": 5126, "count": 2, "type": "VEC3"}]
        scene["animations"] = [{"name": "Dolly", "samplers": [
            {"input": acc, "output": acc + 1, "interpolation": "LINEAR"},
            {"input": acc, "output": acc + 2, "interpolation": "LINEAR"}], "channels": [
            {"sampler": 0, "target": {"node": camera, "path": "translation"}},
            {"sampler": 1, "target": {"node": ball, "path": "translation"}}]}]
        if edit:
            edit(scene)
        with open(path, "w") as f:
            json.dump(scene, f)
        return path

    def local_frame(self, scene, frame, extra=()):
        key = (scene, frame, tuple(extra))
        if key not in self.local:
            out = os.path.join(self.tmp, "local-%d.exr" % len(self.local))
            run(os.path.join(BIN, "envgrid-worker"), "render", scene, "--env", self.env, "-o", out, "-q",
                "--frame", str(frame), "--fps", "4", *self.render_args(list(extra)))
            self.local[key] = out
        return self.local[key]

    def assert_identical(self, a, b):
        r = run(os.path.join(BIN, "envgrid-worker"), "image-diff", a, b, check=False)
        self.assertEqual(r.returncode, 0, r.stdout)

    def new_farm(self, name, **kw):  # kw: Farm's (lease_seconds, state, server_args)
        os.makedirs(os.path.join(self.tmp, name))
        farm = Farm(os.path.join(self.tmp, name), **kw)
        self.addCleanup(farm.stop)
        return farm

    def test_time_limit_fits_spp_or_refuses_by_name(self):
        worker = os.path.join(BIN, "envgrid-worker")
        base = [self.scene, "--env", self.env, "-q", "--width", "32", "--height", "24", "--max-depth", "3"]
        # A limit that loading alone exceeds is refused, naming the option and what took the time.
        out = os.path.join(self.tmp, "too-short.exr")
        r = run(worker, "render", *base, "-o", out, "--spp", "16", "--time-limit", "0.001", check=False)
        self.assertEqual(r.returncode, 1, r.stdout)
        self.assertIn("--time-limit", r.stdout)
        self.assertIn("loading and the prepass took", r.stdout)
        self.assertFalse(os.path.exists(out))
        # A generous one keeps the spp asked, and the EXR says it had a limit.
        out = os.path.join(self.tmp, "generous.exr")
        run(worker, "render", *base, "-o", out, "--spp", "4", "--time-limit", "600")
        self.assertEqual(exr_string_attribute(out, "envgrid:spp"), "4")
        self.assertEqual(float(exr_string_attribute(out, "envgrid:timeLimit")), 600)
        # A farm job's time is its workers': submit refuses the option before reaching any server.
        r = run(os.path.join(BIN, "envgrid-server"), "submit", "--server", "http://127.0.0.1:9", "--token-file",
                self.scene, *base, "-o", out, "--time-limit", "60", check=False)
        self.assertNotEqual(r.returncode, 0, r.stdout)
        self.assertIn("--time-limit is for a local render", r.stdout)

    def test_output_paths_checked_before_any_work(self):
        # Issue 25: a missing output folder is created, and one that cannot be written is refused by name
        # before anything is loaded, learned, rendered or uploaded; a range checks every frame's file.
        worker, server = os.path.join(BIN, "envgrid-worker"), os.path.join(BIN, "envgrid-server")
        base = [self.scene, "--env", self.env, "-q", "--width", "32", "--height", "24", "--spp", "2"]
        made = os.path.join(self.tmp, "made", "deep", "a.exr")
        run(worker, "render", *base, "-o", made, "--preview", os.path.join(self.tmp, "made", "png", "a.png"))
        self.assertTrue(os.path.getsize(made) > 0 and os.path.exists(os.path.join(self.tmp, "made", "png", "a.png")))
        # A folder no one can create (not even root: /proc takes no new entries), a file standing where a
        # folder must be, and a folder given as the file: each refused in under a second, naming the path.
        blocker = os.path.join(self.tmp, "blocker")
        open(blocker, "w").close()
        # (A range's frame 2 as a folder: the third.)
        os.makedirs(os.path.join(self.tmp, "folder", "a.0002.exr"), exist_ok=True)
        folder = os.path.join(self.tmp, "folder")
        for bad, pattern, words in (
                ("/proc/envgrid-out/a.exr", "/proc/envgrid-out/a.####.exr", "cannot create folder /proc/envgrid-out"),
                (os.path.join(blocker, "a.exr"), os.path.join(blocker, "a.####.exr"), blocker + " is not a folder"),
                (os.path.join(folder, "a.0002.exr"), os.path.join(folder, "a.####.exr"), "is a folder, not a file name")):
            for cmd in ([worker, "render", *base, "-o", bad],
                        [worker, "render", *base, "-o", pattern, "--frames", "1-3"],
                        [server, "submit", "--server", "http://127.0.0.1:9", "--token-file", self.scene, *base,
                         "-o", bad]):
                start = time.monotonic()
                r = run(*cmd, check=False)
                self.assertEqual(r.returncode, 1, r.stdout)
                self.assertIn(words, r.stdout)
                self.assertNotIn("learned light grid", r.stdout)
                self.assertLess(time.monotonic() - start, 5, r.stdout)
        # A name the writer cannot take (no .exr): refused before the work, not after it.
        r = run(worker, "render", *base, "-o", os.path.join(self.tmp, "shot.0001"), check=False)
        self.assertEqual(r.returncode, 1, r.stdout)
        self.assertIn("not a .exr file name", r.stdout)
        self.assertNotIn("learned light grid", r.stdout)
        # A server that never answered (a typo in --server): submit gives up within seconds, naming the URL.
        start = time.monotonic()
        r = run(server, "submit", "--server", "http://127.0.0.1:%d" % free_port(), "--token-file", self.scene, *base,
                "-o", os.path.join(self.tmp, "never.exr"), check=False)
        self.assertLess(time.monotonic() - start, 15, r.stdout)
        self.assertEqual(r.returncode, 1, r.stdout)
        self.assertRegex(r.stdout, r"no server answers at http://127\.0\.0\.1:\d+ \(")
        # A preview that cannot be written stops the render before it starts as well.
        r = run(worker, "render", *base, "-o", os.path.join(self.tmp, "ok.exr"), "--preview",
                os.path.join(blocker, "p.png"), check=False)
        self.assertEqual(r.returncode, 1, r.stdout)
        self.assertIn(os.path.join(blocker, "p.png"), r.stdout)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "ok.exr")))

    def test_render_interrupted_writes_a_partial_image(self):
        # Issue 25: Ctrl-C on a local render mid-frame stops it within seconds, exit 130, with what it had
        # as OUT.partial.exr (which says so), never under the asked-for name; during learning, nothing.
        worker = os.path.join(BIN, "envgrid-worker")
        for phase, marker in (("render", "task=render"), ("learn", "task=learn")):
            out = os.path.join(self.tmp, "interrupted-%s.exr" % phase)
            log_path = out + ".log"
            with open(log_path, "w") as log:
                p = subprocess.Popen([worker, "render", self.scene, "--env", self.env, "-o", out, "--width", "320",
                                      "--height", "240", "--spp", "1024", "--max-depth", "8", "--learn-paths",
                                      "1000000"], stdout=log, stderr=subprocess.STDOUT)
            end = time.monotonic() + 120
            while time.monotonic() < end and marker not in open(log_path).read() and p.poll() is None:
                time.sleep(0.05)
            self.assertIsNone(p.poll(), open(log_path).read())
            start = time.monotonic()
            p.send_signal(signal.SIGINT)
            self.assertEqual(p.wait(timeout=10), 130, open(log_path).read()[-2000:])
            self.assertLess(time.monotonic() - start, 5)
            self.assertFalse(os.path.exists(out))
            partial = out.replace(".exr", ".partial.exr")
            if phase == "render":
                done, total = map(int, re.match(r"^(\d+) of (\d+) buckets$",
                                                exr_string_attribute(partial, "envgrid:partial")).groups())
                self.assertLess(done, total)
            else:
                self.assertFalse(os.path.exists(partial))
                self.assertIn("interrupted before rendering", open(log_path).read())

    def test_server_memory_bounded_under_concurrent_jobs(self):
        # Issue 25 item 3: the server's memory must not grow with the jobs in flight. 16 jobs submitted
        # at once, each followed by its own submit (status polls, downloads), on two workers: the server's
        # peak RSS stays under a generous 500 MB (measured 308 MB at 24 and 48 jobs; 951 MB at 24 before
        # the allocator was held to two arenas, docs/farm.md).
        farm = self.new_farm("memory")
        farm.start_worker("a")
        farm.start_worker("b")
        token = os.path.join(farm.state, "admin.token")
        subs = [subprocess.Popen([os.path.join(BIN, "envgrid-server"), "submit", "--server", farm.url, "--token-file",
                                  token, self.scene, "--env", self.env, "-o", os.path.join(farm.root, "m%d.exr" % i),
                                  "-q", "--width", "96", "--height", "64", "--spp", "8", "--gi", "brute", "--seed",
                                  str(i + 1)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                for i in range(16)]
        peak = 0
        while any(p.poll() is None for p in subs):
            peak = max(peak, int(proc_status(farm.server.pid)["VmRSS"].split()[0]) // 1024)
            time.sleep(0.05)
        self.assertEqual([p.returncode for p in subs], [0] * 16)
        self.assertLess(peak, 500, "server peak RSS %d MB with 16 jobs in flight" % peak)

    def test_second_server_on_a_state_folder_is_refused(self):
        # Issue 25: a farm manager owns its state folder. A second server on it exits non-zero within 2 s,
        # naming the owner's pid, and the first keeps serving; once the first is gone (even by SIGKILL,
        # its local workers included) the folder can be served again.
        farm = self.new_farm("owner", server_args=["--local-workers", "1"])
        start = time.monotonic()
        r = subprocess.run([os.path.join(BIN, "envgrid-server"), "serve", "--listen", "127.0.0.1:%d" % free_port(),
                            "--state-dir", farm.state], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           timeout=10)
        self.assertLess(time.monotonic() - start, 2, r.stdout)
        self.assertNotEqual(r.returncode, 0, r.stdout)
        self.assertIn("in use by another envgrid-server (pid %d" % farm.server.pid, r.stdout)
        status, _ = farm.http.call("GET", "/healthz")
        self.assertEqual(status, 200)
        local_workers = children_of(farm.server.pid)
        self.assertEqual(len(local_workers), 1, local_workers)
        farm.server.kill()
        farm.server.wait(timeout=10)
        end = time.monotonic() + 10
        while time.monotonic() < end and any(alive(p) for p in local_workers):
            time.sleep(0.1)
        self.assertFalse(any(alive(p) for p in local_workers), "the local worker outlived its SIGKILLed server")
        farm.start_server()
        status, _ = farm.http.call("GET", "/healthz")
        self.assertEqual(status, 200)

    def test_two_workers_bit_identical_to_local_render(self):
        farm = self.new_farm("two")
        # A fresh server (no job, no task, no counter yet) answers /metrics with zeros, not an error.
        status, metrics = farm.http.call("GET", "/metrics")
        self.assertEqual(status, 200, metrics)
        self.assertIn(b"envgrid_grid_cache_hits_total 0", metrics)
        farm.start_worker("a")
        farm.start_worker("b")
        out = os.path.join(farm.root, "farm.exr")
        job_id, _ = self.submit(farm, out)
        self.assert_identical(out, self.local_render())
        status, job = farm.http.json("GET", "/v1/jobs/" + job_id)
        self.assertEqual(job["state"], "completed")
        self.assertEqual(job["tiles_done"], job["tiles_total"])
        # Progress in converged pixels, and the estimate as the tiles came in: one point per tile (12),
        # falling from near 1 (one tile of 12 in) to the end, where every pixel has converged and the
        # estimate is within 2x of the assembled frame's (each tile was scored alone).
        self.assertEqual((job["pixels_converged"], job["pixels_total"]), (64 * 48, 64 * 48))
        frame = job["frames"][0]
        self.assertEqual((frame["pixels_converged"], frame["pixels_total"]), (64 * 48, 64 * 48))
        series = frame["estimate_series"]
        self.assertEqual(len(series), job["tiles_total"], series)
        self.assertEqual(series[-1]["pixels_converged"], 64 * 48)
        self.assertGreater(series[0]["estimated_rel_mse"], 0.9 * (1 - 1 / len(series)), series)
        final = frame["estimated_rel_mse"]
        # The assembled frame also counts the prepass's samples (envgrid:prepassSamples), which the tiles'
        # estimate has not seen: it falls by the samples they add, (spp + weight x paths / pixels) / spp.
        counted = re.match(r"(\d+) prepass paths in (\d+) pixels, weight ([0-9.e+-]+)",
                           exr_string_attribute(out, "envgrid:prepassSamples"))
        self.assertIsNotNone(counted, "the prepass's samples are counted by default")
        gain = (8 + float(counted[3]) * int(counted[1]) / int(counted[2])) / 8
        self.assertTrue(final / 2 < series[-1]["estimated_rel_mse"] / gain < 2 * final, (series[-1], final, gain))
        self.assertTrue(all(a["seconds"] <= b["seconds"] for a, b in zip(series, series[1:])), series)
        # Learning stopped early (the local render's rounds): the farm learned only those rounds' parts,
        # one per round with the server's 8 parts, and dropped the rest unleased.
        rounds = int(exr_string_attribute(self.local_render(), "envgrid:learnRounds"))
        self.assertLess(rounds, 8, "this frame must stop early, or the test sees nothing")
        self.assertEqual((job["learn_parts_done"], job["learn_parts_total"], job["learn_progress"]), (rounds, rounds, 1.0))
        self.assertFalse(job["grid"]["cache_hit"])
        # The same learning inputs again: the stored blob is reused, no second learning task runs.
        job2, text = self.submit(farm, os.path.join(farm.root, "farm2.exr"))
        self.assertIn("grid cache hit", text)
        self.assert_identical(os.path.join(farm.root, "farm2.exr"), out)
        learned = sum(open(log).read().count('task=%s-learn' % j) for _, log in farm.workers for j in (job_id, job2))
        self.assertGreaterEqual(learned, 1)
        # Learning ran as those parts (any worker) and one merge, and the image above is still
        # bit-identical to the one-pass local render.
        logs = "".join(open(log).read() for _, log in farm.workers)
        parts = set(re.findall(r"task=(%s-learn-part-\d+)" % re.escape(job_id), logs))
        self.assertEqual(len(parts), rounds, sorted(parts))
        self.assertIn("task=%s-learn " % job_id, logs)
        self.assertEqual(sum(open(log).read().count("%s-learn" % job2) for _, log in farm.workers), 0)
        _, metrics = farm.http.call("GET", "/metrics")
        self.assertIn(b"envgrid_grid_cache_hits_total 1", metrics)
        # The classic sampler through the farm matches too.
        out3 = os.path.join(farm.root, "classic.exr")
        self.submit(farm, out3, ["--sampler", "classic"])
        self.assert_identical(out3, self.local_render(["--sampler", "classic"]))
        # Per-pixel adaptive sampling: a pixel's samples depend on its own only, so the farm's tiles are
        # the local render's pixels.
        adaptive = ["--sampler", "classic", "--spp", "16", "--noise-threshold", "0.05", "--min-spp", "8"]
        out4 = os.path.join(farm.root, "adaptive-pixels.exr")
        job4, _ = self.submit(farm, out4, adaptive)
        self.assert_identical(out4, self.local_render(adaptive))
        # The job says the error its EXR estimates.
        _, status4 = farm.http.json("GET", "/v1/jobs/" + job4)
        estimate = status4["frames"][0]["estimated_rel_mse"]
        header = float(exr_string_attribute(out4, "envgrid:estimatedRelMSE"))
        self.assertAlmostEqual(estimate, header, delta=1e-3 * header)  # the header has 4 digits
        # Both EXRs say how they were sampled (spp is then the most a pixel took).
        for exr in (out4, self.local_render(adaptive)):
            self.assertEqual(float(exr_string_attribute(exr, "envgrid:noiseThreshold")), 0.05)
            self.assertEqual(exr_string_attribute(exr, "envgrid:minSpp"), "8")
        # ... and what error they estimate, alike: image-diff above compared their noise channels.
        estimates = [exr_string_attribute(exr, "envgrid:estimatedRelMSE") for exr in (out4, self.local_render(adaptive))]
        self.assertEqual(estimates[0], estimates[1])
        self.assertGreater(float(estimates[0]), 0)
        # The live preview: the frame's size, or a thumbnail of the width asked (height in proportion);
        # asked again, the same bytes; a width that is not a number of pixels is refused.
        def png_size(body):
            self.assertEqual(body[:8], b"\x89PNG\r\n\x1a\n")
            return struct.unpack(">II", body[16:24])
        preview = "/v1/jobs/%s/preview.png" % job_id
        status, full = farm.http.call("GET", preview)
        self.assertEqual((status, png_size(full)), (200, (64, 48)))
        # The server's preview (its frame assembled tile by tile) has the pixels of the finished EXR's.
        from_exr = os.path.join(farm.root, "from-exr.png")
        run(os.path.join(BIN, "envgrid-worker"), "render", self.scene, "--env", self.env, "-o",
            os.path.join(farm.root, "again.exr"), "--preview", from_exr, "-q", *self.render_args([]))
        open(os.path.join(farm.root, "served.png"), "wb").write(full)
        self.assert_identical(os.path.join(farm.root, "served.png"), from_exr)
        self.assertEqual(farm.http.call("GET", preview), (200, full))
        self.assertEqual(png_size(farm.http.call("GET", preview + "?width=16")[1]), (16, 12))
        self.assertEqual(png_size(farm.http.call("GET", preview + "?width=1000")[1]), (64, 48))
        for bad in ("0", "-3", "wide", "70000"):
            status, body = farm.http.call("GET", preview + "?width=" + bad)
            self.assertEqual(status, 400, body)
            self.assertIn(b"width", body)

    def test_lightcache_job_bit_identical_to_local_render(self):
        # gi = lightcache: the prepass (learning + light cache) runs as parts on both workers, is merged
        # once, and its blob (grid + cache) reaches every tile; the image equals the local render bit for
        # bit, for the adaptive and the classic sampler; the same job again reuses the stored blob.
        farm = self.new_farm("lightcache")
        farm.start_worker("a")
        farm.start_worker("b")
        for sampler in ("adaptive", "classic"):
            extra = ["--gi", "lightcache", "--sampler", sampler]
            out = os.path.join(farm.root, "lc-%s.exr" % sampler)
            job_id, text = self.submit(farm, out, extra)
            self.assert_identical(out, self.local_render(extra))
            status, job = farm.http.json("GET", "/v1/jobs/" + job_id)
            self.assertEqual(job["state"], "completed")
            if sampler == "adaptive":
                self.assertEqual((job["learn_parts_done"], job["learn_parts_total"]), (8, 8))
            else:
                # The prepass does not depend on the sampler: the classic job reuses the stored blob.
                self.assertIn("grid cache hit", text)
        # The brute-force image differs (the cache changes what the bounces return).
        r = run(os.path.join(BIN, "envgrid-worker"), "image-diff", os.path.join(farm.root, "lc-adaptive.exr"),
                self.local_render(), check=False)
        self.assertNotEqual(r.returncode, 0, r.stdout)
        # gi = auto: the merged prepass keeps the cache in this closed room, as the local render does,
        # and both EXRs say what was chosen and why.
        extra = ["--gi", "auto"]
        out = os.path.join(farm.root, "auto.exr")
        _, text = self.submit(farm, out, extra)
        self.assertIn("gi lightcache (auto)", text)
        self.assert_identical(out, self.local_render(extra))
        for path in (out, self.local_render(extra)):
            self.assertEqual(exr_string_attribute(path, "envgrid:giChosen"), "lightcache")
            self.assertIn("expected cache answers per sample", exr_string_attribute(path, "envgrid:giReason"))

    def test_frame_range_bit_identical_to_local_frames(self):
        # An animated range on two workers: every frame equals `render --frame N` bit for bit; frames 0-4
        # (0 to 1 s at 4 fps) all differ and each learns; frame 5 (1.25 s) holds the last pose, so it
        # reuses frame 4's grid; the EXRs carry frame, fps and time.
        farm = self.new_farm("range")
        farm.start_worker("a")
        farm.start_worker("b")
        scene = self.animated_scene()
        # Into folders that do not exist yet: submit creates them before it submits (issue 25).
        out = os.path.join(farm.root, "renders", "shot", "shot.####.exr")
        job_id, text = self.submit(farm, out, ["--frames", "0-5", "--fps", "4"], scene=scene)
        self.assertIn("5 grids to learn, 1 reused between frames", text)
        status, job = farm.http.json("GET", "/v1/jobs/" + job_id)
        self.assertEqual((job["state"], job["frames_total"], job["frames_done"]), ("completed", 6, 6), job)
        self.assertEqual((job["grids_learned"], job["grids_reused"]), (5, 1))
        by_frame = {f["frame"]: f for f in job["frames"]}
        self.assertEqual(by_frame[5]["grid"]["learned_by_frame"], 4)
        self.assertEqual(by_frame[5]["grid"]["digest"], by_frame[4]["grid"]["digest"])
        self.assertEqual(len({f["grid"]["digest"] for f in job["frames"]}), 5)
        for n in range(6):
            path = os.path.join(farm.root, "renders", "shot", "shot.%04d.exr" % n)
            self.assert_identical(path, self.local_frame(scene, n))
            self.assertEqual(exr_string_attribute(path, "envgrid:frame"), str(n))
            self.assertEqual(float(exr_string_attribute(path, "envgrid:time")), n / 4.0)
        # The local range (`render --frames`, which reuses frame 4's grid for frame 5 too) gives the same bits.
        local = os.path.join(farm.root, "local", "local.##.exr")
        r = run(os.path.join(BIN, "envgrid-worker"), "render", scene, "--env", self.env, "-o", local, "-q",
                "--frames", "0-5", "--fps", "4", *self.render_args([]))
        self.assertEqual(r.stdout.count("-> "), 6, r.stdout)
        for n in range(6):
            self.assert_identical(os.path.join(farm.root, "local", "local.%02d.exr" % n), self.local_frame(scene, n))
        # Frame 5's learning ran nowhere: one merge per learned frame.
        logs = "".join(open(log).read() for _, log in farm.workers)
        merges = set(re.findall(r"task=(%s-f\d+-learn) " % re.escape(job_id), logs))
        self.assertEqual(merges, {"%s-f%d-learn" % (job_id, n) for n in range(5)})
        # One frame's image through the API; the job-level image of a range names the frames endpoint.
        status, body = farm.http.call("GET", "/v1/jobs/%s/frames/3/image.exr" % job_id)
        self.assertEqual((status, body), (200, open(os.path.join(farm.root, "renders", "shot", "shot.0003.exr"), "rb").read()))
        status, body = farm.http.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        self.assertEqual(status, 409)
        self.assertIn(b"/frames/{n}/image.exr", body)
        self.assertEqual(farm.http.call("GET", "/v1/jobs/%s/frames/9/image.exr" % job_id)[0], 404)
        # An animation the loader refuses is refused at submission, naming the channel and the reason.
        def decreasing(scene_json):
            import base64
            buf = scene_json["buffers"][-1]
            blob = bytearray(base64.b64decode(buf["uri"].split(",", 1)[1]))
            blob[0:8] = struct.pack("<2f", 1.0, 0.5)
            buf["uri"] = "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()
        bad = self.animated_scene("bad.gltf", decreasing)
        r = run(os.path.join(BIN, "envgrid-server"), "submit", "--server", farm.url, "--token-file",
                os.path.join(farm.state, "admin.token"), bad, "--env", self.env, "-o", out, "-q", "--frames", "0-2",
                check=False)
        self.assertEqual(r.returncode, 3, r.stdout)
        self.assertIn("animations[0] 'Dolly' channels[0]", r.stdout)
        self.assertIn("not strictly increasing", r.stdout)

    def test_static_range_learns_once(self):
        # Nothing moves (the demo has no animation): three frames learn once, and each equals the still.
        farm = self.new_farm("static")
        farm.start_worker("a")
        out = os.path.join(farm.root, "still.####.exr")
        job_id, text = self.submit(farm, out, ["--frames", "1-5x2"])
        self.assertIn("1 grids to learn, 2 reused between frames", text)
        status, job = farm.http.json("GET", "/v1/jobs/" + job_id)
        self.assertEqual((job["frames_done"], job["grids_learned"], job["grids_reused"]), (3, 1, 2), job)
        logs = open(farm.workers[0][1]).read()
        self.assertEqual(len(set(re.findall(r"task=(%s-f\d+-learn) " % re.escape(job_id), logs))), 1)
        for n in (1, 3, 5):
            self.assert_identical(os.path.join(farm.root, "still.%04d.exr" % n), self.local_render())
        # The same range again: the grid cache answers every frame.
        job2, text = self.submit(farm, os.path.join(farm.root, "again.####.exr"), ["--frames", "1-5x2"])
        self.assertIn("0 grids to learn, 0 reused between frames, 3 cache hits", text)

    def test_failed_frame_fails_alone(self):
        # Frames are independent for retries: a frame whose task fails on 3 workers fails, the others
        # complete (equal to their local renders), and the job ends failed naming the frame.
        farm = self.new_farm("framefail")
        h = farm.http
        files = {"room.gltf": h.upload(open(self.scene, "rb").read()),
                 "room.bin": h.upload(open(os.path.join(self.scene_dir, "room.bin"), "rb").read())}
        env = h.upload(open(self.env, "rb").read())
        # One tile per frame, no prepass: tasks f0, f1, f2 in lease order.
        request = {"scene": {"main": "room.gltf", "files": files}, "env": env, "env_name": "sky.exr", "width": 16,
                   "height": 16, "bucket": 16, "spp": 2, "sampler": "classic", "gi": "brute", "frames": "0-2"}
        status, job = h.json("POST", "/v1/jobs", request)
        self.assertEqual(status, 201, job)
        fakes = []
        for name in ("holder", "f1", "f2", "f3"):
            status, w = h.json("POST", "/v1/workers/register", {"name": name, "threads": 1}, token=farm.worker_token)
            self.assertEqual(status, 200, w)
            fakes.append(w["worker_id"])
        lease = lambda w: h.json("POST", "/v1/workers/%s/lease" % w, {}, token=farm.worker_token)[1]
        fail = lambda w, t: h.json("POST", "/v1/tasks/%s/fail" % t["task_id"],
                                   {"worker_id": w, "lease_id": t["lease_id"], "message": "injected failure"},
                                   token=farm.worker_token)[0]
        held = lease(fakes[0])  # frame 0's tile, held so that the others lease frame 1's
        self.assertEqual(held["frame"], 0)
        for w in fakes[1:]:
            t = lease(w)
            self.assertEqual(t["frame"], 1, t)
            self.assertEqual(fail(w, t), 200)
        self.assertEqual(fail(fakes[0], held), 200)  # frame 0 back in the queue (one failure, not three)
        farm.start_worker("real")
        job = farm.wait_job(job["id"])
        self.assertEqual((job["state"], job["frames_done"], job["frames_failed"]), ("failed", 2, 1), job)
        self.assertIn("1 frame failed: 1 (first: task %s-f1-tile-0 failed on 3 workers)" % job["id"],
                      [e["message"] for e in job["errors"]])
        states = {f["frame"]: f["state"] for f in job["frames"]}
        self.assertEqual(states, {0: "completed", 1: "failed", 2: "completed"})
        self.assertEqual(h.call("GET", "/v1/jobs/%s/frames/1/image.exr" % job["id"])[0], 409)
        for n in (0, 2):
            status, exr = h.call("GET", "/v1/jobs/%s/frames/%d/image.exr" % (job["id"], n))
            self.assertEqual(status, 200)
            path = os.path.join(farm.root, "f%d.exr" % n)
            open(path, "wb").write(exr)
            local = os.path.join(farm.root, "local%d.exr" % n)
            run(os.path.join(BIN, "envgrid-worker"), "render", self.scene, "--env", self.env, "-o", local, "-q",
                "--width", "16", "--height", "16", "--spp", "2", "--sampler", "classic", "--gi", "brute", "--frame",
                str(n))
            self.assert_identical(path, local)

    def test_stalled_connections_do_not_starve_the_server(self):
        # 64 clients that send half a request and stall (a slow link, a stuck worker, anyone) must not
        # hold every connection thread: /healthz, a lease and a job status still answer at once.
        farm = self.new_farm("stalled")
        status, w = farm.http.json("POST", "/v1/workers/register", {"name": "probe", "threads": 1},
                                   token=farm.worker_token)
        self.assertEqual(status, 200, w)
        stalled = []
        try:
            for _ in range(64):
                s = socket.create_connection(("127.0.0.1", farm.port))
                s.sendall(b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 1000\r\n\r\n{\"scene\"")
                stalled.append(s)
            time.sleep(0.5)  # every stalled connection has been accepted and holds its thread by now
            for probe in ("/healthz", "/v1/jobs"):
                t0 = time.time()
                with urllib.request.urlopen(urllib.request.Request(
                        farm.url + probe, headers={"Authorization": "Bearer " + farm.http.token}), timeout=5) as r:
                    self.assertEqual(r.status, 200)
                # Seconds would mean it waited for a stalled connection's thread (the read timeout).
                self.assertLess(time.time() - t0, 2.0, probe)
            t0 = time.time()
            status, _ = farm.http.json("POST", "/v1/workers/%s/lease" % w["worker_id"], {}, token=farm.worker_token)
            self.assertEqual(status, 204)
            self.assertLess(time.time() - t0, 2.0, "lease")
        finally:
            for s in stalled:
                s.close()

    def test_full_state_disk_507_not_ready_bounded_submit_nothing_lost(self):
        # The state folder on a 64 MiB tmpfs (needs root to mount; skipped elsewhere).
        root = os.path.join(self.tmp, "fulldisk")
        mnt = os.path.join(root, "state-fs")
        os.makedirs(mnt)
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", mnt], stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
        if r.returncode != 0:
            self.skipTest("cannot mount a tmpfs here: " + r.stdout.strip())
        self.addCleanup(lambda: subprocess.run(["umount", "-l", mnt]))
        farm = Farm(root, lease_seconds=3, state=os.path.join(mnt, "state"), server_args=["--min-free-bytes", "8388608"])
        self.addCleanup(farm.stop)
        filler = os.path.join(mnt, "filler")

        def fill(leave):
            with open(filler, "ab") as f:
                try:
                    while True:
                        free = os.statvfs(mnt).f_bavail * os.statvfs(mnt).f_frsize
                        if free <= leave:
                            break
                        f.write(b"\0" * min(1 << 20, free - leave))
                        f.flush()
                except OSError:
                    pass  # full

        # Below --min-free-bytes: not ready, uploads 507 naming the free space, one error line, and submit
        # stops at once with the server's words.
        fill(4 << 20)
        status, body = farm.http.json("GET", "/readyz")
        self.assertEqual(status, 503, body)
        self.assertIn("bytes free, below --min-free-bytes 8388608", body["reason"])
        for i in range(3):
            status, body = farm.http.json("PUT", "/v1/assets/" + hashlib.sha256(b"x%d" % i).hexdigest(), b"x%d" % i)
            self.assertEqual(status, 507, body)
            self.assertIn("--min-free-bytes", body["error"])
        t0 = time.time()
        r = run(os.path.join(BIN, "envgrid-server"), "submit", "--server", farm.url, "--token-file",
                os.path.join(farm.state, "admin.token"), self.scene, "--env", self.env, "-o",
                os.path.join(root, "x.exr"), "-q", check=False)
        self.assertNotEqual(r.returncode, 0, r.stdout)
        self.assertIn("upload refused (507)", r.stdout)
        self.assertIn("free space on the server", r.stdout)
        self.assertLess(time.time() - t0, 30)
        self.assertEqual(open(farm.logs[-1]).read().count("storage failing"), 1)
        os.remove(filler)
        self.assertEqual(farm.http.json("GET", "/readyz")[0], 200)
        # Full mid-job (every byte taken: the database cannot commit either): the workers keep their
        # results and retry, and once space is back the job completes, equal to the local render.
        farm.start_worker("a")
        out = os.path.join(root, "full.exr")
        job_id, _ = self.submit(farm, out, ["--spp", "48"], wait=False)
        self.wait_for_log(farm.workers[0][1], r"task done.*-tile-", "no tile was done")
        fill(0)
        time.sleep(4)
        os.remove(filler)
        job = farm.wait_job(job_id)
        self.assertEqual(job["state"], "completed", job)
        status, exr = farm.http.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        self.assertEqual(status, 200)
        open(out, "wb").write(exr)
        self.assert_identical(out, self.local_render(["--spp", "48"]))
        worker_log = open(farm.workers[0][1]).read()
        self.assertIn("server error, retrying", worker_log)
        self.assertIn("status=507", worker_log)
        self.assertIn("storage writable again", open(farm.logs[-1]).read())

    def test_retention_deletes_exactly_what_it_should(self):
        # --retention-days of 10 s: a job is deleted 10 s after it ended, with the assets only it used;
        # assets a kept job references stay, and so does an asset uploaded recently that no job uses yet.
        period = 10.0
        farm = self.new_farm("retention", server_args=["--retention-days", repr(period / 86400)])
        farm.start_worker("a")
        store = os.path.join(farm.state, "assets")
        stored = lambda: {f for d in os.listdir(store) if len(d) == 2 for f in os.listdir(os.path.join(store, d))}
        def digest(path):
            with open(path, "rb") as f:
                return hashlib.sha256(f.read()).hexdigest()
        shared = {digest(p) for p in (self.scene, os.path.join(self.scene_dir, "room.bin"), self.env)}

        def eventually_stored(expected):
            # A sweep deletes the job, then the assets it alone used: wait for the sweep to finish.
            end = time.time() + 5
            while stored() != expected and time.time() < end:
                time.sleep(0.05)
            self.assertEqual(stored(), expected)
        job_a, _ = self.submit(farm, os.path.join(farm.root, "a.exr"), ["--spp", "1", "--seed", "1"])
        ended_a = time.time()
        after_a = stored()
        time.sleep(2.5)  # B ends well after A: the 1 s sweeps cannot delete both at once
        job_b, _ = self.submit(farm, os.path.join(farm.root, "b.exr"), ["--spp", "1", "--seed", "2"])
        after_b = stored()
        only_b = after_b - after_a
        self.assertTrue(shared <= after_a and len(after_a - shared) >= 3 and len(only_b) >= 3, (after_a, only_b))
        time.sleep(max(0.0, ended_a + period - 2 - time.time()))
        fresh = farm.http.upload(b"uploaded for a job not submitted yet")
        fresh_at = time.time()
        while farm.http.json("GET", "/v1/jobs/" + job_a)[0] == 200:
            self.assertLess(time.time(), ended_a + period + 5, "job A outlived its retention")
            time.sleep(0.1)
        # A is gone with everything only it used; B and its assets (and the shared ones) are kept.
        self.assertEqual(farm.http.json("GET", "/v1/jobs/" + job_b)[0], 200)
        eventually_stored(only_b | shared | {fresh})
        while farm.http.json("GET", "/v1/jobs/" + job_b)[0] == 200:
            self.assertLess(time.time(), ended_a + 2 * period + 10, "job B outlived its retention")
            time.sleep(0.1)
        # B is gone and nothing references the scene any more; the fresh upload stays while it is younger
        # than the period (on a loaded machine B ends late enough for the same sweep to take it too).
        eventually_stored({fresh} if time.time() < fresh_at + period - 1 else set())
        _, metrics = farm.http.call("GET", "/metrics")
        self.assertIn(b"envgrid_retention_jobs_deleted_total 2", metrics)
        self.assertEqual(farm.http.json("GET", "/v1/jobs")[1]["jobs"], [])

    def test_worker_killed_mid_range(self):
        # A worker killed while it holds a tile of a range job: its lease expires, another worker takes the
        # task, and every frame completes, equal to the local render of that frame.
        farm = self.new_farm("killrange", lease_seconds=2)
        heavy = ["--spp", "48"]
        scene = self.animated_scene()
        victim = farm.start_worker("victim")
        job_id, _ = self.submit(farm, os.path.join(farm.root, "k.####.exr"), ["--frames", "2-4", "--fps", "4"] + heavy,
                                wait=False, scene=scene)
        self.kill_holding_a_lease(victim, farm.workers[0][1], r"-f3-tile-")
        farm.start_worker("survivor")
        job = farm.wait_job(job_id)
        self.assertEqual((job["state"], job["frames_done"]), ("completed", 3), job)
        _, metrics = farm.http.call("GET", "/metrics")
        self.assertGreaterEqual(int(re.search(rb"envgrid_lease_expiries_total (\d+)", metrics).group(1)), 1)
        for n in (2, 3, 4):
            status, exr = farm.http.call("GET", "/v1/jobs/%s/frames/%d/image.exr" % (job_id, n))
            self.assertEqual(status, 200)
            path = os.path.join(farm.root, "k%d.exr" % n)
            open(path, "wb").write(exr)
            self.assert_identical(path, self.local_frame(scene, n, heavy))

    def test_worker_killed_mid_tile(self):
        farm = self.new_farm("killworker", lease_seconds=2)
        heavy = ["--spp", "96"]
        victim = farm.start_worker("victim")
        job_id, _ = self.submit(farm, os.path.join(farm.root, "x.exr"), heavy, wait=False)
        # Kill the victim while it holds a lease on a tile (kill_holding_a_lease). The survivor starts
        # only then: started with the victim, it could take every tile first (seen under load in CI once
        # learning got faster), and the victim would never hold one.
        self.kill_holding_a_lease(victim, farm.workers[0][1], r"-tile-")
        farm.start_worker("survivor")
        job = farm.wait_job(job_id)
        self.assertEqual(job["state"], "completed", job)
        # The victim died holding a lease: it expired and the task went back to the queue.
        _, metrics = farm.http.call("GET", "/metrics")
        expiries = int(re.search(rb"envgrid_lease_expiries_total (\d+)", metrics).group(1))
        self.assertGreaterEqual(expiries, 1, metrics)
        status, exr = farm.http.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        self.assertEqual(status, 200)
        out = os.path.join(farm.root, "after-kill.exr")
        open(out, "wb").write(exr)
        self.assert_identical(out, self.local_render(heavy))

    def wait_for_log(self, log_path, pattern, failure, timeout=60):
        end = time.time() + timeout
        log = ""
        while time.time() < end:
            with open(log_path) as f:
                log = f.read()
            if re.search(pattern, log):
                return
            time.sleep(0.05)
        self.fail("%s in %d s; its log:\n%s" % (failure, timeout, log[-4000:]))

    def assert_completed_without_expiry(self, farm, job_id, out, extra):
        """The job completes with no lease expired, and its image (written to out) equals the local render."""
        job = farm.wait_job(job_id)
        self.assertEqual(job["state"], "completed", job)
        _, metrics = farm.http.call("GET", "/metrics")
        self.assertEqual(int(re.search(rb"envgrid_lease_expiries_total (\d+)", metrics).group(1)), 0, metrics)
        status, exr = farm.http.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        self.assertEqual(status, 200)
        open(out, "wb").write(exr)
        self.assert_identical(out, self.local_render(extra))

    def kill_holding_a_lease(self, victim, log_path, task_pattern, timeout=120):
        """SIGKILLs `victim` at a moment it holds a leased task whose id matches task_pattern, never by
        timing: frozen (SIGSTOP) as soon as its log shows such a task started, it is killed only if its log
        shows that task not done; otherwise it resumes and the next such task is waited for. A kill that
        landed between tasks, or after the last, once left no lease to expire (issue 25)."""
        end = time.time() + timeout
        tried = set()
        while time.time() < end:
            started = [t for t in re.findall(r'msg="task started" task=(\S+)', open(log_path).read())
                       if re.search(task_pattern, t) and t not in tried]
            if not started:
                time.sleep(0.02)
                continue
            victim.send_signal(signal.SIGSTOP)
            log = open(log_path).read()
            task = started[-1]
            tried.add(task)
            if 'msg="task done" task=%s ' % task not in log:
                victim.send_signal(signal.SIGKILL)
                victim.wait(timeout=10)
                return task
            victim.send_signal(signal.SIGCONT)
        self.fail("the victim never held a task matching %s; its log:\n%s" % (task_pattern, open(log_path).read()[-4000:]))

    def wait_for_tile_start(self, log_path, after=0, timeout=60):
        # The task id of the first tile the worker writing log_path starts (after byte `after`).
        end = time.time() + timeout
        while time.time() < end:
            with open(log_path) as f:
                log = f.read()[after:]
            m = re.search(r"msg=\"task started\" task=(\S+-tile-\S+)", log)
            if m:
                return m.group(1)
            time.sleep(0.05)
        self.fail("no tile started in %d s; log:\n%s" % (timeout, log[-3000:]))

    def test_server_sigterm_mid_job_drains_then_resumes(self):
        # Issue 25: SIGTERM to a serving server with a local worker mid-tile: the worker finishes and
        # uploads its tile while the server still listens, then both exit (0) within the drain deadline;
        # restarted, the server finishes the job and the image equals the local render bit for bit.
        farm = self.new_farm("stop", server_args=["--local-workers", "1", "--worker-threads", "1",
                                                  "--drain-seconds", "60"])
        heavy = ["--spp", "96"]
        out = os.path.join(farm.root, "stopped.exr")
        job_id, _ = self.submit(farm, out, heavy, wait=False)
        server_log = farm.logs[-1]
        tile = self.wait_for_tile_start(server_log)
        local_workers = children_of(farm.server.pid)
        start = time.monotonic()
        farm.server.send_signal(signal.SIGTERM)
        self.assertEqual(farm.server.wait(timeout=70), 0, open(server_log).read()[-3000:])
        self.assertLess(time.monotonic() - start, 65)
        self.assertFalse(any(alive(p) for p in local_workers), "a local worker outlived its server")
        log = open(server_log).read()
        self.assertRegex(log, r"msg=\"task done\" task=%s status=200" % re.escape(tile))
        self.assertNotIn("did not finish in time", log)
        farm.server_args = []
        farm.start_server()
        farm.start_worker("after")
        self.assert_completed_without_expiry(farm, job_id, out, heavy)

    def test_drain_and_sigterm_lose_no_work(self):
        # A worker drained through the API, and one sent SIGTERM, each finish the tile they hold, upload
        # it and exit 0; nothing is leased twice (no lease expires) and the image equals the local render.
        farm = self.new_farm("drain")
        heavy = ["--spp", "96"]
        out = os.path.join(farm.root, "drained.exr")
        a = farm.start_worker("a")
        job_id, _ = self.submit(farm, out, heavy, wait=False)
        a_log = farm.workers[-1][1]
        tile_a = self.wait_for_tile_start(a_log)
        worker_a = re.search(r"msg=registered worker=(worker-[0-9a-f]+)", open(a_log).read()).group(1)
        status, body = farm.http.json("POST", "/v1/workers/%s/drain" % worker_a)
        self.assertEqual((status, body), (200, {"worker_id": worker_a, "draining": True}))
        self.assertEqual(a.wait(timeout=120), 0)
        log = open(a_log).read()
        self.assertRegex(log, r"msg=\"task done\" task=%s status=200" % re.escape(tile_a))
        self.assertIn("drained by the server", log)
        b = farm.start_worker("b")
        b_log = farm.workers[-1][1]
        tile_b = self.wait_for_tile_start(b_log)
        b.send_signal(signal.SIGTERM)
        self.assertEqual(b.wait(timeout=120), 0)
        self.assertRegex(open(b_log).read(), r"msg=\"task done\" task=%s status=200" % re.escape(tile_b))
        farm.start_worker("c")
        self.assert_completed_without_expiry(farm, job_id, out, heavy)
        self.assertEqual(farm.http.json("POST", "/v1/workers/worker-000000/drain")[0], 404)

    def test_requeue_failed_tiles_completes_the_job(self):
        """A tile that failed on 3 workers fails its frame and the job; POST /v1/jobs/{id}/requeue-failed puts
        it (and the tiles canceled with it) back, the job runs again and its image equals the one the same
        request rendered before. The grid comes from the grid cache (a first job learned it), so the failed
        frame has its grid and only tiles failed."""
        farm = self.new_farm("requeue")
        h = farm.http
        w = farm.start_worker("a")
        first = os.path.join(farm.root, "first.exr")
        self.submit(farm, first)
        w.send_signal(signal.SIGTERM)
        self.assertEqual(w.wait(timeout=60), 0)
        job_id, text = self.submit(farm, os.path.join(farm.root, "second.exr"), wait=False)
        self.assertIn("grid cache hit", text)
        wh = Http(farm.url, farm.worker_token)
        failed_tile = None
        for k in range(3):  # three workers fail the same (first queued) tile
            _, reg = wh.json("POST", "/v1/workers/register", {"name": "faulty-%d" % k, "threads": 1})
            status, task = wh.json("POST", "/v1/workers/%s/lease" % reg["worker_id"], {})
            self.assertEqual((status, task["kind"]), (200, "tile"), task)
            failed_tile = failed_tile or task["task_id"]
            self.assertEqual(task["task_id"], failed_tile)
            status, _ = wh.json("POST", "/v1/tasks/%s/fail" % task["task_id"],
                                {"worker_id": reg["worker_id"], "lease_id": task["lease_id"], "message": "GPU fell off"})
            self.assertEqual(status, 200)
        status, job = h.json("GET", "/v1/jobs/" + job_id)
        self.assertEqual((job["state"], job["tiles_failed"]), ("failed", 1), job)
        # The tile view says who failed the tile and why, oldest first; the other tasks have no list.
        status, tasks = h.json("GET", "/v1/jobs/%s/tasks" % job_id)
        failed = [t for t in tasks["tasks"] if t["id"] == failed_tile][0]
        self.assertEqual((failed["attempts"], [f["message"] for f in failed["failures"]]), (3, ["GPU fell off"] * 3))
        self.assertEqual(len({f["worker_id"] for f in failed["failures"]}), 3, failed)
        self.assertTrue(all("failures" not in t for t in tasks["tasks"] if t["id"] != failed_tile), tasks)
        status, r = h.json("POST", "/v1/jobs/%s/requeue-failed" % job_id)
        self.assertEqual(status, 200, r)
        self.assertEqual(r["tasks_requeued"], job["tiles_total"], r)  # the failed one and the canceled rest
        self.assertEqual((r["job"]["state"], r["job"]["tiles_failed"]), ("queued", 0), r)
        status, tasks = h.json("GET", "/v1/jobs/%s/tasks" % job_id)
        self.assertEqual([t["attempts"] for t in tasks["tasks"] if t["id"] == failed_tile], [0])
        farm.start_worker("b")
        job = farm.wait_job(job_id)
        self.assertEqual(job["state"], "completed", job)
        status, exr = h.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        again = os.path.join(farm.root, "again.exr")
        open(again, "wb").write(exr)
        self.assert_identical(again, first)

    def test_requeue_failed_learning_and_gridless_frames(self):
        """requeue-failed puts back any failed frame: a classic-sampler job (no grid at all) whose tile failed
        on 3 workers, and an adaptive job whose learning failed on 3 workers (its rounds held back, its merge
        and tiles canceled with the frame). Both then complete, equal to their local renders."""
        farm = self.new_farm("requeue-learning")
        h = farm.http
        wh = Http(farm.url, farm.worker_token)
        faulty = [wh.json("POST", "/v1/workers/register", {"name": "faulty-%d" % k, "threads": 1})[1]["worker_id"]
                  for k in range(3)]

        def fail_first_task_three_times(kind):
            failed = None
            for worker in faulty:
                status, task = wh.json("POST", "/v1/workers/%s/lease" % worker, {})
                self.assertEqual((status, task["kind"]), (200, kind), task)
                failed = failed or task["task_id"]
                self.assertEqual(task["task_id"], failed)
                # While leased, the tile view says how long ago the worker last renewed its lease.
                leased = [t for t in h.json("GET", "/v1/jobs/%s/tasks" % task["job_id"])[1]["tasks"] if t["id"] == failed]
                self.assertEqual(leased[0]["state"], "leased", leased)
                self.assertLess(leased[0]["seconds_since_heartbeat"], 30, leased)
                status, _ = wh.json("POST", "/v1/tasks/%s/fail" % failed,
                                    {"worker_id": worker, "lease_id": task["lease_id"], "message": "disk fell off"})
                self.assertEqual(status, 200)
            return failed

        classic = ["--sampler", "classic"]
        classic_id, _ = self.submit(farm, os.path.join(farm.root, "classic.exr"), classic, wait=False)
        fail_first_task_three_times("tile")
        adaptive_id, _ = self.submit(farm, os.path.join(farm.root, "adaptive.exr"), wait=False)
        failed_part = fail_first_task_three_times("learn_part")
        for job_id in (classic_id, adaptive_id):
            status, job = h.json("GET", "/v1/jobs/" + job_id)
            self.assertEqual(job["state"], "failed", job)
        status, tasks = h.json("GET", "/v1/jobs/%s/tasks" % adaptive_id)
        before = {t["id"]: t["state"] for t in tasks["tasks"]}
        self.assertEqual(before[failed_part], "failed", before)
        self.assertTrue(all(s in ("failed", "canceled") for s in before.values()), before)
        for job_id in (classic_id, adaptive_id):
            status, r = h.json("POST", "/v1/jobs/%s/requeue-failed" % job_id)
            self.assertEqual(status, 200, r)
            self.assertEqual(r["tasks_requeued"], len(h.json("GET", "/v1/jobs/%s/tasks" % job_id)[1]["tasks"]), r)
            self.assertNotEqual(r["job"]["state"], "failed", r)
        status, tasks = h.json("GET", "/v1/jobs/%s/tasks" % adaptive_id)
        after = {t["id"]: (t["kind"], t["state"], t["attempts"]) for t in tasks["tasks"]}
        self.assertEqual(after[failed_part], ("learn_part", "queued", 0), after)
        # Tiles and the merge wait for the grid; rounds from the third wait for the stopping rule.
        self.assertTrue(all(st == "blocked" for k, st, _ in after.values() if k in ("tile", "learn")), after)
        self.assertIn("blocked", [st for k, st, _ in after.values() if k == "learn_part"], after)
        self.assertEqual(h.json("POST", "/v1/jobs/%s/requeue-failed" % adaptive_id)[1]["tasks_requeued"], 0)
        farm.start_worker("good")
        for job_id, out, extra in ((classic_id, "classic.exr", classic), (adaptive_id, "adaptive.exr", [])):
            job = farm.wait_job(job_id)
            self.assertEqual(job["state"], "completed", job)
            status, exr = h.call("GET", "/v1/jobs/%s/image.exr" % job_id)
            open(os.path.join(farm.root, out), "wb").write(exr)
            self.assert_identical(os.path.join(farm.root, out), self.local_render(extra))

    def test_admin_cli_lists_and_acts(self):
        """envgrid-server jobs / job ACTION / workers / worker ACTION: the dashboard's lists and actions from a
        shell. Each action says what each id answered and "N of M applied", exits 0 only when all were;
        --state applies to every job in a state, and a delete by state needs --yes."""
        farm = self.new_farm("admin-cli")
        admin = [os.path.join(BIN, "envgrid-server")]
        conn = ["--server", farm.url, "--token-file", os.path.join(farm.state, "admin.token")]
        cli = lambda *a, check=True: run(*admin, a[0], *conn, *a[1:], check=check)
        ids = [self.submit(farm, os.path.join(farm.root, "a.exr"), ["--seed", str(k)], wait=False)[0] for k in range(3)]
        table = cli("jobs").stdout
        self.assertTrue(all(re.search(r"^%s\s+queued" % i, table, re.M) for i in ids), table)
        self.assertIn("3 jobs", table)
        r = cli("job", "pause", ids[0], "job-0000000000000000", check=False)
        self.assertEqual(r.returncode, 1, r.stdout)
        self.assertIn("%s: paused" % ids[0], r.stdout)
        self.assertIn("job-0000000000000000: not applied (404)", r.stdout)
        self.assertIn("job pause: 1 of 2 applied", r.stdout)
        self.assertEqual([j["id"] for j in json.loads(cli("jobs", "--state", "paused", "--json").stdout)], [ids[0]])
        r = cli("job", "cancel", "--state", "queued")
        self.assertIn("job cancel: 3 of 3 applied", r.stdout)
        self.assertEqual(cli("job", "pause", ids[1], check=False).returncode, 1)  # ended: 409, said so
        r = cli("job", "delete", "--state", "canceled", check=False)
        self.assertEqual(r.returncode, 2, r.stdout)
        self.assertIn("--yes", r.stdout)
        self.assertEqual(len(json.loads(cli("jobs", "--json").stdout)), 3)  # nothing deleted
        r = cli("job", "delete", "--state", "canceled", "--yes")
        self.assertIn("job delete: 3 of 3 applied", r.stdout)
        self.assertEqual(json.loads(cli("jobs", "--json").stdout), [])
        w = farm.start_worker("w")
        end = time.time() + 30
        while time.time() < end and not json.loads(cli("workers", "--json").stdout):
            time.sleep(0.1)
        workers = json.loads(cli("workers", "--json").stdout)
        self.assertEqual([x["name"] for x in workers], ["w"], workers)
        self.assertRegex(cli("workers").stdout, r"%s\s+w\s+working" % workers[0]["id"])
        r = cli("worker", "drain", workers[0]["id"])
        self.assertIn("worker drain: 1 of 1 applied", r.stdout)
        self.assertEqual(w.wait(timeout=60), 0)
        r = cli("worker", "remove", workers[0]["id"])
        self.assertIn("removed, 0 task(s) requeued", r.stdout)
        self.assertEqual(json.loads(cli("workers", "--json").stdout), [])

    def test_scale_down_two_of_three_workers(self):
        """Three workers on a job, then two get SIGTERM at once while they hold tiles (a Kubernetes scale-down
        from 3 to 1): both finish and upload their tile and exit 0, no lease expires, nothing is rendered
        twice, and the image equals the local render."""
        farm = self.new_farm("scaledown")
        heavy = ["--spp", "96", "--width", "160", "--height", "120"]  # 80 tiles: every worker gets some
        out = os.path.join(farm.root, "scaled.exr")
        for name in ("a", "b", "c"):
            farm.start_worker(name)
        job_id, _ = self.submit(farm, out, heavy, wait=False)
        (a, a_log), (b, b_log) = farm.workers[0], farm.workers[1]
        held = [self.wait_for_tile_start(a_log), self.wait_for_tile_start(b_log)]
        a.send_signal(signal.SIGTERM)
        b.send_signal(signal.SIGTERM)
        self.assertEqual((a.wait(timeout=120), b.wait(timeout=120)), (0, 0))
        for log, tile in ((a_log, held[0]), (b_log, held[1])):
            self.assertRegex(open(log).read(), r"msg=\"task done\" task=%s status=200" % re.escape(tile))
        job = farm.wait_job(job_id)
        self.assertEqual(job["state"], "completed", job)
        _, metrics = farm.http.call("GET", "/metrics")
        self.assertEqual(int(re.search(rb"envgrid_lease_expiries_total (\d+)", metrics).group(1)), 0, metrics)
        started = re.findall(r"msg=\"task started\" task=(\S+)", "".join(open(l).read() for _, l in farm.workers))
        tiles = [t for t in started if "-tile-" in t]
        self.assertEqual(len(tiles), len(set(tiles)), "a tile rendered twice")
        status, exr = farm.http.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        self.assertEqual(status, 200)
        open(out, "wb").write(exr)
        self.assert_identical(out, self.local_render(heavy))

    def test_server_killed_and_restarted(self):
        farm = self.new_farm("killserver")
        heavy = ["--spp", "48"]
        farm.start_worker("a")
        farm.start_worker("b")
        job_id, _ = self.submit(farm, os.path.join(farm.root, "x.exr"), heavy, wait=False)
        end = time.time() + 120
        while time.time() < end:
            _, job = farm.http.json("GET", "/v1/jobs/" + job_id)
            if job["tiles_done"] >= 2:
                break
            time.sleep(0.05)
        farm.server.send_signal(signal.SIGKILL)
        farm.server.wait()
        time.sleep(0.5)
        farm.start_server()
        job = farm.wait_job(job_id)
        self.assertEqual(job["state"], "completed", job)
        status, exr = farm.http.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        out = os.path.join(farm.root, "after-restart.exr")
        open(out, "wb").write(exr)
        self.assert_identical(out, self.local_render(heavy))
        # No finished tile was rendered again: every tile task was completed exactly once.
        logs = "".join(open(log).read() for _, log in farm.workers)
        done = re.findall(r'msg="task done" task=(%s-tile-\d+)' % job_id, logs)
        self.assertEqual(len(done), job["tiles_total"], "tiles rendered %d times for %d tiles" % (len(done), job["tiles_total"]))
        self.assertEqual(len(set(done)), len(done))

    def test_uploads_auth_and_hostile_scene(self):
        farm = self.new_farm("api")
        h = farm.http
        data = b"some asset bytes"
        d = hashlib.sha256(data).hexdigest()
        self.assertEqual(h.call("PUT", "/v1/assets/" + d, data, content_type="application/octet-stream")[0], 201)
        self.assertEqual(h.call("PUT", "/v1/assets/" + d, data, content_type="application/octet-stream")[0], 200)
        wrong = hashlib.sha256(b"other").hexdigest()
        status, body = h.call("PUT", "/v1/assets/" + wrong, data, content_type="application/octet-stream")
        self.assertEqual(status, 422, body)  # schema-valid, but the body is not that asset
        self.assertEqual(h.call("HEAD", "/v1/assets/" + wrong)[0], 404)
        status, body = h.call("PUT", "/v1/assets/" + d[:-1], data, content_type="application/octet-stream")
        self.assertEqual((status, json.loads(body)["error"][:7]), (400, "digest:"), body)
        # Every answer is JSON, the ones httplib would make itself included: no such path, a method the
        # path does not have (with Allow), a method HTTP parsers do not know.
        status, body = h.call("GET", "/v1/no-such-thing")
        self.assertEqual((status, "no such endpoint" in json.loads(body)["error"]), (404, True), body)
        req = urllib.request.Request(farm.url + "/v1/jobs", method="DELETE")
        req.add_header("Authorization", "Bearer " + h.token)
        with self.assertRaises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=10)
        self.assertEqual((e.exception.code, e.exception.headers["Allow"]), (405, "GET, HEAD, POST"))
        self.assertIn("not allowed", json.loads(e.exception.read())["error"])
        with socket.create_connection(("127.0.0.1", farm.port), timeout=10) as c:
            c.sendall(b"QUERY /v1/jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            answer = b""
            while chunk := c.recv(65536):
                answer += chunk
        self.assertTrue(answer.startswith(b"HTTP/1.1 405"), answer[:200])
        self.assertIn(b'"error":"method QUERY is not one this API has', answer)
        self.assertEqual(h.call("GET", "/v1/assets/" + d)[1], data)
        # Tokens: none, wrong, and the worker's token on an admin endpoint.
        self.assertEqual(h.call("GET", "/v1/jobs", token="")[0], 401)
        self.assertEqual(h.call("GET", "/v1/jobs", token="not-a-token")[0], 401)
        self.assertEqual(h.call("GET", "/v1/jobs", token=farm.worker_token)[0], 401)
        self.assertEqual(h.call("POST", "/v1/workers/register", {"name": "x", "threads": 1})[0], 401)
        # The contract is served as built, without a token.
        contract = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "proto", "openapi.yaml")
        self.assertEqual(h.call("GET", "/v1/openapi.yaml", token=""), (200, open(contract, "rb").read()))
        # Validation names the field.
        env = h.upload(open(self.env, "rb").read())
        gltf = h.upload(open(self.scene, "rb").read())
        base = {"scene": {"main": "room.gltf", "files": {"room.gltf": gltf}}, "env": env}
        for bad, field in (({"spp": 0}, "spp"), ({"colour": 1}, "colour"), ({"width": "wide"}, "width"),
                           ({"sampler": "magic"}, "sampler")):
            status, err = h.json("POST", "/v1/jobs", {**base, **bad})
            self.assertEqual(status, 400, err)
            self.assertIn(field, err["error"])
        # A .gltf that references ../../etc/passwd is refused, naming the problem; the server keeps serving.
        hostile = json.load(open(self.scene))
        hostile["buffers"][0]["uri"] = "../../etc/passwd"
        hd = h.upload(json.dumps(hostile).encode())
        status, err = h.json("POST", "/v1/jobs", {"scene": {"main": "evil.gltf", "files": {"evil.gltf": hd}}, "env": env})
        self.assertEqual(status, 422, err)
        self.assertIn("../../etc/passwd", err["error"])
        self.assertIn("outside", err["error"])
        status, err = h.json("POST", "/v1/jobs", {"scene": {"main": "a.gltf", "files": {"a.gltf": hd, "../x": hd}}, "env": env})
        self.assertEqual(status, 422, err)  # the schema admits any key: the path's meaning is refused
        self.assertEqual(h.call("GET", "/healthz")[0], 200)
        self.assertEqual(h.json("GET", "/readyz")[0], 200)

    def test_failing_task_fails_the_job_with_the_workers_messages(self):
        farm = self.new_farm("failing")
        h = farm.http
        # A bundle the server accepts (complete and closed) whose texture the workers cannot decode.
        scene = json.load(open(self.scene))
        scene["images"] = [{"uri": "fake.png"}]
        scene["textures"] = [{"source": 0}]
        scene["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
        files = {"room.gltf": h.upload(json.dumps(scene).encode()),
                 "room.bin": h.upload(open(os.path.join(self.scene_dir, "room.bin"), "rb").read()),
                 "fake.png": h.upload(b"this is not a PNG")}
        env = h.upload(open(self.env, "rb").read())
        farm.start_worker("a")
        farm.start_worker("b")
        end = time.time() + 30
        while time.time() < end and not all("registered" in open(log).read() for _, log in farm.workers):
            time.sleep(0.05)
        status, job = h.json("POST", "/v1/jobs", {"scene": {"main": "room.gltf", "files": files}, "env": env,
                                                 "width": 32, "height": 24, "spp": 1, "learn_paths": 1000})
        self.assertEqual(status, 201, job)
        job = farm.wait_job(job["id"], timeout=120)
        self.assertEqual(job["state"], "failed", job)
        workers = {e["worker"] for e in job["errors"] if e["worker"]}
        self.assertEqual(len(workers), 2, job["errors"])
        self.assertTrue(all("fake.png" in e["message"] for e in job["errors"] if e["worker"]), job["errors"])
        self.assertEqual(h.call("GET", "/healthz")[0], 200)
        # The dashboard's actions on it: it has ended, so it cannot be paused but can be deleted (once); a
        # worker can be removed.
        self.assertEqual(h.json("POST", "/v1/jobs/%s/pause" % job["id"])[0], 409)
        status, listing = h.json("GET", "/v1/workers")
        self.assertEqual([w["tasks_failed"] >= 1 for w in listing["workers"]], [True, True], listing)
        self.assertTrue(all(w["version"] for w in listing["workers"]), listing)
        self.assertEqual(h.json("DELETE", "/v1/jobs/" + job["id"]), (200, {"job_id": job["id"], "deleted": True}))
        self.assertEqual(h.json("GET", "/v1/jobs/" + job["id"])[0], 404)
        self.assertEqual(h.json("DELETE", "/v1/jobs/" + job["id"])[0], 404)
        gone = listing["workers"][0]["id"]
        status, r = h.json("DELETE", "/v1/workers/" + gone)
        self.assertEqual((status, r["removed"]), (200, True), r)
        self.assertNotIn(gone, [w["id"] for w in h.json("GET", "/v1/workers")[1]["workers"]])
        self.assertEqual(h.json("DELETE", "/v1/workers/" + gone)[0], 404)

    def test_assembled_exr_names_the_ignored_extensions(self):
        # The farm's EXR says what the render left out, as the local render's does.
        farm = self.new_farm("ignored")
        h = farm.http
        scene = json.load(open(self.scene))
        scene["extensionsUsed"] = ["KHR_materials_sheen"]
        scene["materials"][0].setdefault("extensions", {})["KHR_materials_sheen"] = {"sheenColorFactor": [1, 1, 1]}
        files = {"room.gltf": h.upload(json.dumps(scene).encode()),
                 "room.bin": h.upload(open(os.path.join(self.scene_dir, "room.bin"), "rb").read())}
        env = h.upload(open(self.env, "rb").read())
        farm.start_worker("a")
        status, job = h.json("POST", "/v1/jobs", {"scene": {"main": "room.gltf", "files": files}, "env": env,
                                                 "width": 32, "height": 24, "spp": 1, "learn_paths": 1000})
        self.assertEqual(status, 201, job)
        job = farm.wait_job(job["id"], timeout=120)
        self.assertEqual(job["state"], "completed", job)
        status, exr = h.call("GET", "/v1/jobs/%s/image.exr" % job["id"])
        self.assertEqual(status, 200)
        out = os.path.join(farm.root, "ignored.exr")
        open(out, "wb").write(exr)
        self.assertEqual(exr_string_attribute(out, "envgrid:ignored"), "KHR_materials_sheen: sheen ignored on 1 material")
        # The demo scene as it is: nothing ignored, no attribute.
        plain = os.path.join(farm.root, "plain.exr")
        self.submit(farm, plain, ["--spp", "1"])
        self.assertIsNone(exr_string_attribute(plain, "envgrid:ignored"))

    def test_queue_depth_storage_metrics_and_access_log(self):
        # The autoscaler's endpoint: work waiting and running, before and after a job; one access-log
        # line per request in the server's log; storage sizes in /metrics.
        farm = self.new_farm("queue")
        status, q = farm.http.json("GET", "/v1/queue")
        self.assertEqual(status, 200, q)
        self.assertEqual((q["tasks_queued"], q["tasks_running"], q["jobs_active"], q["workers"]), (0, 0, 0, 0), q)
        job_id, _ = self.submit(farm, os.path.join(farm.root, "q.exr"), ["--spp", "1"], wait=False)
        status, q = farm.http.json("GET", "/v1/queue")
        self.assertGreater(q["tasks_queued"] + q["tasks_blocked"], 0, q)
        self.assertEqual((q["tasks_running"], q["jobs_active"]), (0, 1), q)
        farm.start_worker("a")
        self.assertEqual(farm.wait_job(job_id)["state"], "completed")
        status, q = farm.http.json("GET", "/v1/queue")
        self.assertEqual((q["tasks_queued"], q["tasks_blocked"], q["tasks_running"], q["jobs_active"]), (0, 0, 0, 0), q)
        self.assertEqual(q["workers"], 1, q)
        with open(farm.logs[-1]) as f:
            log = f.read()
        self.assertRegex(log, r"msg=request method=GET path=/v1/queue status=200 body_bytes=\d+ remote=127\.0\.0\.1")
        self.assertRegex(log, r"msg=request method=POST path=/v1/jobs status=201")
        # Storage in /metrics: the database and the assets (at least the map that was uploaded), and the
        # free space of the state folder.
        _, metrics = farm.http.call("GET", "/metrics")
        gauge = lambda name: int(re.search(rb"\n" + name.encode() + rb" (\d+)\n", metrics).group(1))
        self.assertGreater(gauge("envgrid_database_bytes"), 0, metrics)
        self.assertGreaterEqual(gauge("envgrid_assets_bytes"), os.path.getsize(self.env), metrics)
        self.assertGreaterEqual(gauge("envgrid_assets_count"), 4, metrics)  # scene, buffer, map, image at least
        self.assertGreater(gauge("envgrid_state_free_bytes"), 0, metrics)

    def test_duplicate_and_late_results_change_nothing(self):
        farm = self.new_farm("dup", lease_seconds=3)
        h = farm.http
        wh = Http(farm.url, farm.worker_token)
        _, reg = wh.json("POST", "/v1/workers/register", {"name": "manual", "threads": 1})
        wid = reg["worker_id"]
        job_id, _ = self.submit(farm, os.path.join(farm.root, "x.exr"), ["--sampler", "classic"], wait=False)
        status, task = wh.json("POST", "/v1/workers/%s/lease" % wid, {})
        self.assertEqual(status, 200)
        self.assertEqual(task["kind"], "tile")
        # Render the tile the way a worker does: through a real worker process is simpler, so start one and
        # let it finish the job, then replay this lease's completion with the stored and with a foreign result.
        farm.start_worker("real")
        job = farm.wait_job(job_id)
        self.assertEqual(job["state"], "completed")
        status, exr_before = h.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        foreign = wh.upload(b"ENVGTILE" + b"\0" * 100)
        status, err = wh.json("POST", "/v1/tasks/%s/complete" % task["task_id"],
                              {"worker_id": wid, "lease_id": task["lease_id"], "result": foreign, "seconds": 1, "samples": 1})
        self.assertEqual(status, 409, err)
        # The stored result of that tile (found in the server's asset store by its header), sent again late
        # under the expired lease: accepted as a no-op.
        import struct
        stored = None
        for dirpath, _, files in os.walk(os.path.join(farm.state, "assets")):
            for f in files:
                head = open(os.path.join(dirpath, f), "rb").read(32)
                r = task["rect"]
                if head[:8] == b"ENVGTILE" and struct.unpack("<4i", head[16:32]) == (r["x0"], r["y0"], r["x1"], r["y1"]):
                    stored = f
        self.assertIsNotNone(stored)
        status, err = wh.json("POST", "/v1/tasks/%s/complete" % task["task_id"],
                              {"worker_id": wid, "lease_id": task["lease_id"], "result": stored, "seconds": 1, "samples": 1})
        self.assertEqual(status, 200, err)
        status, exr_after = h.call("GET", "/v1/jobs/%s/image.exr" % job_id)
        self.assertEqual(exr_before, exr_after)
        _, job_after = h.json("GET", "/v1/jobs/" + job_id)
        self.assertEqual(job_after["image_digest"], job["image_digest"])
        self.assertEqual(job_after["state"], "completed")

    def test_api_json_fuzzed_over_http(self):
        """Mutated JSON bodies on every POST endpoint: each answer is a 2xx/4xx with a JSON error, never a 5xx,
        and the server still serves a valid job afterwards. Deterministic (seeded)."""
        import random
        farm = self.new_farm("fuzzapi")
        h = farm.http
        wh = Http(farm.url, farm.worker_token)
        env = h.upload(open(self.env, "rb").read())
        gltf = h.upload(open(self.scene, "rb").read())
        binary = h.upload(open(os.path.join(self.scene_dir, "room.bin"), "rb").read())
        job = {"scene": {"main": "room.gltf", "files": {"room.gltf": gltf, "room.bin": binary}}, "env": env,
               "width": 16, "height": 8, "spp": 1, "learn_paths": 1000, "max_depth": 2, "sampler": "adaptive",
               "tiles": "16x32", "grid": "100x50", "bucket": 8, "seed": 3, "env_rotation": 10, "env_intensity": 1}
        _, reg = wh.json("POST", "/v1/workers/register", {"name": "fuzzer", "threads": 1})
        wid = reg["worker_id"]
        bodies = [("POST", "/v1/jobs", h, job),
                  ("POST", "/v1/workers/register", wh, {"name": "w", "threads": 2}),
                  ("POST", "/v1/workers/%s/lease" % wid, wh, {}),
                  ("POST", "/v1/tasks/t-1/heartbeat", wh, {"worker_id": wid, "lease_id": "l", "progress": 0.5}),
                  ("POST", "/v1/tasks/t-1/complete", wh, {"worker_id": wid, "lease_id": "l", "result": env,
                                                           "seconds": 1, "samples": 1}),
                  ("POST", "/v1/tasks/t-1/fail", wh, {"worker_id": wid, "lease_id": "l", "message": "x"})]
        rng = random.Random(20261213)
        odd_values = [None, True, False, 0, -1, 1 << 31, -(1 << 63), 1 << 64, 1e308, -1e308, 1e-320, 0.5, "", "x" * 5000,
                      "../../etc/passwd", "\u0000", "\ud800", [], [[[[[[[[[[[]]]]]]]]]]], {}, {"a": {"b": {}}},
                      "16x0", "0x0", "-4x8", "99999999x99999999", "NaN", "Infinity", env.upper(), env[:-1]]

        def mutate(value, depth=0):
            if isinstance(value, dict) and value and depth < 3:
                v = dict(value)
                key = rng.choice(list(v))
                op = rng.randrange(5)
                if op == 0:
                    del v[key]
                elif op == 1:
                    v[key] = rng.choice(odd_values)
                elif op == 2:
                    v[key] = mutate(v[key], depth + 1)
                elif op == 3:
                    v[rng.choice(["extra", key.upper(), key + " ", ""])] = rng.choice(odd_values)
                else:
                    v[key] = [v[key]]
                return v
            return rng.choice(odd_values)

        def raw_mutations(text):
            b = bytearray(text.encode())
            op = rng.randrange(4)
            if op == 0 and b:
                return bytes(b[:rng.randrange(len(b))])  # truncated
            if op == 1 and b:
                for _ in range(rng.randrange(1, 4)):
                    b[rng.randrange(len(b))] = rng.randrange(256)
                return bytes(b)
            if op == 2:
                return b"[" * 10000 + b"]" * 10000  # deep nesting
            return text.encode().replace(b":", b":" + b"1" * rng.randrange(1, 400), 1)  # long number

        sent = 0
        for round_ in range(120):
            for method, path, client, body in bodies:
                v = body
                for _ in range(rng.randrange(1, 4)):
                    v = mutate(v)
                payloads = [json.dumps(v).encode(), raw_mutations(json.dumps(body))]
                for data in payloads:
                    status, raw = client.call(method, path, data)
                    sent += 1
                    self.assertLess(status, 500, "%s %s %r -> %d %r" % (method, path, data[:300], status, raw[:300]))
                    if status >= 400 and status != 401:
                        err = json.loads(raw)
                        self.assertTrue(isinstance(err.get("error"), str) and err["error"], raw)
        self.assertGreater(sent, 1000)
        self.assertEqual(h.call("GET", "/healthz")[0], 200)
        status, created = h.json("POST", "/v1/jobs", job)
        self.assertEqual(status, 201, created)
        status, listing = h.json("GET", "/v1/jobs")
        self.assertEqual(status, 200)

    def test_behind_nginx_tls_and_cache(self):
        """deploy/nginx/envgrid.conf in front of the server (its ports, certificate and cache folder
        substituted): submit and two workers over TLS with the farm's own certificate render the local
        render's bits; every asset the workers fetched twice through nginx left the server once (the
        rest from nginx's cache, the second worker's fetch a HIT); a cached asset still needs a valid token."""
        nginx = nginx_binary()
        farm = self.new_farm("nginx")
        d = farm.root
        cert, key = os.path.join(d, "cert.pem"), os.path.join(d, "key.pem")
        run("openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", cert, "-days", "1",
            "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1")
        port = free_port()
        here = os.path.dirname(os.path.abspath(__file__))
        site = open(os.path.join(here, "..", "..", "deploy", "nginx", "envgrid.conf")).read()
        for old, new in (("server 127.0.0.1:8420;", "server 127.0.0.1:%d;" % farm.port),
                         ("listen 443 ssl;", "listen 127.0.0.1:%d ssl;" % port),
                         ("/etc/ssl/envgrid/cert.pem", cert), ("/etc/ssl/envgrid/key.pem", key),
                         ("/var/cache/nginx/envgrid", os.path.join(d, "nginx-cache"))):
            self.assertEqual(site.count(old), 1, "deploy/nginx/envgrid.conf no longer has '%s'" % old)
            site = site.replace(old, new)
        temp = os.path.join(d, "nginx-temp")
        os.makedirs(temp)
        conf = os.path.join(d, "nginx.conf")
        with open(conf, "w") as f:
            f.write("%serror_log %s/nginx-error.log;\npid %s/nginx.pid;\nevents {}\nhttp {\n"
                    "log_format cache '$request_method $uri $status $upstream_cache_status';\n"
                    "access_log %s/nginx-access.log cache;\n" % ("user root;\n" if os.geteuid() == 0 else "", d, d, d)
                    + "".join("%s_temp_path %s/%s;\n" % (t, temp, t) for t in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"))
                    + site + "}\n")
        proxy = subprocess.Popen([nginx, "-p", d, "-c", conf, "-g", "daemon off;"], stdout=subprocess.DEVNULL,
                                 stderr=open(os.path.join(d, "nginx-stderr.log"), "w"))
        try:
            url = "https://127.0.0.1:%d" % port
            for _ in range(100):
                if subprocess.run(["curl", "-fs", "--cacert", cert, url + "/healthz"], capture_output=True).returncode == 0:
                    break
                time.sleep(0.1)
            else:
                self.fail("nginx did not start: " + open(os.path.join(d, "nginx-stderr.log")).read())
            for name in ("a", "b"):
                farm.start_worker(name, url=url, extra=["--ca-file", cert])
            out = os.path.join(d, "via-nginx.exr")
            job_id, _ = self.submit(farm, out, url=url, client=["--ca-file", cert])
            self.assert_identical(out, self.local_render())
            # Without the farm's certificate a client refuses the proxy (TLS is really checked).
            r = subprocess.run([os.path.join(BIN, "envgrid-server"), "submit", "--server", url, "--token-file",
                                os.path.join(farm.state, "admin.token"), self.scene, "--env", self.env, "-o", out + "2",
                                "-q", "--width", "8", "--height", "8"], capture_output=True, text=True, timeout=120)
            self.assertNotEqual(r.returncode, 0, r.stdout)
            # The frame's light-grid blob (what every worker fetches per frame): whoever asks nginx for it,
            # and however often, the server sent it once; the answers are its bytes.
            status, job = farm.http.json("GET", "/v1/jobs/" + job_id)
            digest = job["grid"]["digest"]
            for _ in range(3):
                r = subprocess.run(["curl", "-fs", "-D", "-", "-o", os.path.join(d, "blob"), "--cacert", cert, "-H",
                                    "Authorization: Bearer " + farm.worker_token, url + "/v1/assets/" + digest],
                                   capture_output=True, text=True)
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertEqual(hashlib.sha256(open(os.path.join(d, "blob"), "rb").read()).hexdigest(), digest)
            self.assertIn("X-Cache-Status: HIT", r.stdout)
            access = open(os.path.join(d, "nginx-access.log")).read()
            server_log = "".join(open(p).read() for p in farm.logs)
            self.assertGreaterEqual(len(re.findall(r"^(GET|HEAD) /v1/assets/%s 200 " % digest, access, re.M)), 3)
            self.assertEqual(server_log.count("path=/v1/assets/" + digest + " status=200"), 1,
                             [l for l in access.splitlines() if digest in l])
            # A cached asset needs a token as the server's own does.
            for token, expected in (("", 401), ("wrong", 401), (farm.worker_token, 200)):
                r = subprocess.run(["curl", "-s", "-o", "/dev/null", "-w", "%{http_code}", "--cacert", cert, "-H",
                                    "Authorization: Bearer " + token, url + "/v1/assets/" + digest], capture_output=True, text=True)
                self.assertEqual(int(r.stdout), expected, token)
            # Errors pass through as the server wrote them.
            r = subprocess.run(["curl", "-s", "--cacert", cert, url + "/v1/no-such-thing"], capture_output=True, text=True)
            self.assertIn("no such endpoint", r.stdout)
        finally:
            proxy.terminate()
            proxy.wait(timeout=30)

    def test_dashboard_in_a_browser(self):
        """The dashboard in headless chromium (tests/integration/dashboard_browser.py): login form only
        without a token, a wrong token refused, pause / resume a job, the preview growing tile by tile,
        the job completed, a worker drained. Screenshots in build/dashboard-screenshots."""
        farm = self.new_farm("browser")
        here = os.path.dirname(os.path.abspath(__file__))
        shots = os.path.join(os.path.dirname(BIN), "dashboard-screenshots")
        shutil.rmtree(shots, ignore_errors=True)
        r = subprocess.run([contract_python(), os.path.join(here, "dashboard_browser.py"), BIN, farm.url, farm.http.token,
                            os.path.join(farm.state, "worker.token"), self.scene, self.env, farm.state, shots],
                           capture_output=True, text=True, timeout=540)
        self.assertEqual(r.returncode, 0, r.stdout[-10000:] + r.stderr[-10000:])
        self.assertIn("all seen", r.stdout)
        self.assertTrue(any(n.startswith("03-jobs") for n in os.listdir(shots)), os.listdir(shots))

    def test_api_conforms_to_openapi(self):
        """proto/openapi.yaml against the server with requests generated from it (schemathesis, a bounded
        seeded run: tests/integration/api_contract.py), and schema-generated odd jobs that the server accepts
        never break /metrics, /readyz, /v1/queue or the job list."""
        farm = self.new_farm("contract")
        h = farm.http
        env = h.upload(open(self.env, "rb").read())
        gltf = h.upload(open(self.scene, "rb").read())
        binary = h.upload(open(os.path.join(self.scene_dir, "room.bin"), "rb").read())
        bundle = os.path.join(farm.root, "bundle.json")
        with open(bundle, "w") as f:
            json.dump({"scene": {"main": "room.gltf", "files": {"room.gltf": gltf, "room.bin": binary}}, "env": env}, f)
        here = os.path.dirname(os.path.abspath(__file__))
        r = subprocess.run([contract_python(), os.path.join(here, "api_contract.py"), farm.url, h.token, farm.worker_token,
                            bundle, os.path.join(here, "..", "..", "proto", "openapi.yaml"), farm.root,
                            "--examples", "25"], capture_output=True, text=True, timeout=540)
        self.assertEqual(r.returncode, 0, r.stdout[-20000:] + r.stderr[-5000:])
        self.assertIn("accepted of", r.stdout)
        print(r.stdout[-1500:])
        self.assertEqual(h.call("GET", "/healthz")[0], 200)


    # --- the Python client (proto/python) ---------------------------------------------------------

    def client_module(self):
        """envgrid_client as `pip install ./proto/python` installs it (into a folder of this test), or,
        where no pip with setuptools is at hand, from the source tree."""
        source = os.path.join(REPO, "proto", "python")
        target = os.path.join(self.tmp, "client-site")
        if not os.path.isdir(target):
            r = subprocess.run([contract_python(), "-m", "pip", "install", "--quiet", "--no-deps", "--target",
                                target, source], capture_output=True, text=True)
            if r.returncode != 0:
                print("pip install ./proto/python not possible here (%s): importing the source" % r.stderr[-300:])
                target = source
        if target not in sys.path:
            sys.path.insert(0, target)
        import envgrid_client
        return envgrid_client

    def job_options(self, extra=()):
        """FarmTest.RENDER as JobRequest fields (the CLI's --max-depth is max_depth)."""
        args = self.render_args(list(extra))
        opts = dict(zip(args[::2], args[1::2]))
        out = {}
        for flag, value in opts.items():
            key = flag[2:].replace("-", "_")
            out[key] = int(value) if re.fullmatch(r"-?\d+", value) else value
        return out

    def test_python_client_covers_the_contract(self):
        try:
            import yaml
        except ImportError:
            self.skipTest("python3-yaml is not installed (deploy/setup.sh installs it)")
        ec = self.client_module()
        with open(os.path.join(REPO, "proto", "openapi.yaml")) as f:
            spec = yaml.safe_load(f)
        import inspect
        seen = set()
        for path, item in spec["paths"].items():
            shared = item.get("parameters", [])
            for method, op in item.items():
                if method == "parameters":
                    continue
                oid = op["operationId"]
                seen.add(oid)
                self.assertIn(oid, ec.OPERATIONS, "the client has no call for " + oid)
                self.assertEqual(ec.OPERATIONS[oid], (method.upper(), path), oid)
                params = []
                for p in shared + op.get("parameters", []):
                    if "$ref" in p:
                        p = spec["components"]["parameters"][p["$ref"].split("/")[-1]]
                    params.append(p)
                name = re.sub(r"(?<!^)(?=[A-Z])", "_", oid).lower()
                call = getattr(ec.Client, name, None)
                self.assertTrue(callable(call), "Client.%s (for %s) is missing" % (name, oid))
                sig = list(inspect.signature(call).parameters.values())[1:]
                positional = [a.name for a in sig if a.default is inspect.Parameter.empty]
                keywords = [a.name for a in sig if a.default is not inspect.Parameter.empty]
                self.assertEqual(positional[:len([p for p in params if p["in"] == "path"])],
                                 [p["name"] for p in params if p["in"] == "path"], oid + ": path parameters")
                for q in (p["name"] for p in params if p["in"] == "query"):
                    self.assertIn(q, keywords, "%s: query parameter %s is not a keyword of Client.%s" % (oid, q, name))
                if "requestBody" in op:
                    self.assertGreater(len(positional), len([p for p in params if p["in"] == "path"]),
                                       oid + " takes a body")
        self.assertEqual(set(ec.OPERATIONS), seen, "the client calls operations the contract does not have")

    def test_python_client_submits_waits_and_downloads(self):
        ec = self.client_module()
        farm = self.new_farm("pyclient")
        farm.start_worker("a")
        client = ec.Client(farm.url, farm.http.token)
        self.assertTrue(client.auth_check())
        seen = []
        job = client.submit(self.scene, self.env, **self.job_options())
        done = client.wait(job["id"], progress=lambda j: seen.append(ec.progress_fraction(j)), poll_seconds=0.2,
                           timeout=300)
        self.assertEqual(done["state"], "completed")
        self.assertEqual(seen[-1], 1.0)
        self.assertTrue(all(a <= b for a, b in zip(seen, seen[1:])), seen)
        out = client.download(job["id"], os.path.join(farm.root, "made", "here", "py.exr"))
        self.assert_identical(out, self.local_render())
        # The second submission uploads nothing (every asset is on the server) and is the same image.
        puts = []
        real_put = client.put_asset
        client.put_asset = lambda d, data: puts.append(d) or real_put(d, data)
        again = client.submit(self.scene, self.env, **self.job_options())
        client.wait(again["id"], timeout=300, poll_seconds=0.2)
        self.assertEqual(puts, [])
        # The first event of the stream is the whole state, with the jobs in it.
        event, data = next(iter(client.events(max_seconds=1)))
        self.assertEqual(event, "state")
        self.assertIn(job["id"], [j["id"] for j in data["jobs"]])

    def test_python_client_errors_carry_the_servers_message(self):
        ec = self.client_module()
        farm = self.new_farm("pyclient-errors")
        with self.assertRaises(ec.ApiError) as bad_token:
            ec.Client(farm.url, "not-the-token").list_jobs()
        self.assertEqual(bad_token.exception.status, 401)
        status, raw = farm.http.call("GET", "/v1/jobs", token="not-the-token")
        self.assertIn(json.loads(raw)["error"], str(bad_token.exception))
        client = ec.Client(farm.url, farm.http.token)
        with self.assertRaises(ec.ApiError) as bad_field:
            client.submit(self.scene, self.env, **self.job_options(["--spp", "-3"]))
        self.assertEqual(bad_field.exception.status, 400)
        self.assertIn("spp", bad_field.exception.message)
        # A scene that references a file that is not there: refused before anything is uploaded.
        broken = os.path.join(self.tmp, "broken.gltf")
        with open(self.scene) as f:
            doc = json.load(f)
        doc["buffers"][0]["uri"] = "missing.bin"
        with open(broken, "w") as f:
            json.dump(doc, f)
        with self.assertRaises(ec.BundleError) as missing:
            client.submit(broken, self.env)
        self.assertIn("missing.bin", str(missing.exception))
        with self.assertRaises(ec.ApiError) as nobody:
            ec.Client("http://127.0.0.1:%d" % free_port(), "t", timeout=2).healthz()
        self.assertIn("not answering", str(nobody.exception))
        # A failed job raises JobFailed with the workers' messages (a map the worker cannot read).
        farm.start_worker("a")
        bad_map = os.path.join(self.tmp, "not-a-map.exr")
        with open(bad_map, "wb") as f:
            f.write(b"this is not an EXR")
        try:
            job = client.submit(self.scene, bad_map, **self.job_options())
        except ec.ApiError as e:  # refused at submission: the message names the map
            self.assertIn("not-a-map.exr", e.message + str(e))
        else:
            with self.assertRaises(ec.JobFailed) as failed:
                client.wait(job["id"], timeout=300, poll_seconds=0.2)
            self.assertIn("failed", str(failed.exception))

def nginx_binary():
    return shutil.which("nginx") or next((p for p in ("/usr/sbin/nginx",) if os.path.exists(p)), None)

def contract_python():
    """A python that has schemathesis: ENVGRID_CONTRACT_PYTHON, else this one (.ci/run installs it)."""
    return os.environ.get("ENVGRID_CONTRACT_PYTHON", sys.executable)


if __name__ == "__main__":
    BIN = os.path.abspath(sys.argv[1])
    # The contract test needs schemathesis (PyPI); without it the test is skipped (ctest: exit code 77).
    if any(a.endswith("test_api_conforms_to_openapi") for a in sys.argv[2:]):
        if subprocess.run([contract_python(), "-c", "import schemathesis"], capture_output=True).returncode != 0:
            print("schemathesis not installed for %s: skipped" % contract_python())
            sys.exit(77)
    if any(a.endswith("test_dashboard_in_a_browser") for a in sys.argv[2:]):
        have = subprocess.run([contract_python(), "-c", "import selenium"], capture_output=True).returncode == 0
        if not have or not all(os.path.exists(p) for p in ("/usr/bin/chromium", "/usr/bin/chromedriver")):
            print("chromium, chromium-driver or selenium not installed (deploy/test_tools.sh installs them): skipped")
            sys.exit(77)
    if any(a.endswith("test_behind_nginx_tls_and_cache") for a in sys.argv[2:]):
        if not nginx_binary() or not shutil.which("openssl") or not shutil.which("curl"):
            print("nginx, openssl or curl not installed (deploy/test_tools.sh installs them): skipped")
            sys.exit(77)
    unittest.main(argv=[sys.argv[0]] + sys.argv[2:], verbosity=2)
