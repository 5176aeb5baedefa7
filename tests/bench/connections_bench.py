#!/usr/bin/env python3
"""Latency of /healthz and of a lease while the server holds many connections, some of them stalled.

usage: connections_bench.py BIN_DIR [--connections 500] [--stalled 64] [--seconds 10]
                             [--configs 16:5,256:0]   (http threads : keep-alive seconds, 0 = off)

For each configuration: a fresh server; STALLED clients send half a request and stop; the other
CONNECTIONS - STALLED clients each send GET /v1/queue every --interval seconds (1: a worker polling for
work) on one connection (reopened when the server closes it), from a child process; a probe measures
GET /healthz and POST /v1/workers/{id}/lease (a fresh connection each, as a worker's first request) every
50 ms. Prints the probes' median, 99th percentile and maximum, and how many probes failed (5 s timeout).
"""
import argparse, http.client, json, os, signal, socket, subprocess, sys, tempfile, threading, time, shutil

from local_server import start_server


def percentile(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))] if v else float("nan")


def run(args, threads, keep_alive):
    root = tempfile.mkdtemp(prefix="envgrid-conn-bench-")
    server, _, port = start_server(args.bin, os.path.join(root, "state"),
                                   ["--http-threads", str(threads), "--keep-alive", str(keep_alive)],
                                   log=os.path.join(root, "server.log"))
    try:
        worker_token = open(os.path.join(root, "state", "worker.token")).read().strip()
        admin_token = open(os.path.join(root, "state", "admin.token")).read().strip()
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        c.request("POST", "/v1/workers/register", json.dumps({"name": "probe", "threads": 1}),
                  {"Authorization": "Bearer " + worker_token, "Content-Type": "application/json"})
        worker = json.loads(c.getresponse().read())["worker_id"]
        c.close()
        stalled = []
        for _ in range(args.stalled):
            s = socket.create_connection(("127.0.0.1", port))
            s.sendall(b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 1000\r\n\r\n{\"scene\"")
            stalled.append(s)
        stop = [time.time() + 3600]
        busy_errors = [0]

        def busy():
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            while time.time() < stop[0]:
                try:
                    conn.request("GET", "/v1/queue", headers={"Authorization": "Bearer " + admin_token})
                    conn.getresponse().read()
                    time.sleep(args.interval)
                except Exception:
                    busy_errors[0] += 1
                    conn.close()
                    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
                    time.sleep(0.05)
            conn.close()

        child = os.fork()
        if child == 0:
            # The busy clients, in their own process so that the probe's timing is not theirs.
            stop[0] = time.time() + args.seconds + 2
            clients = [threading.Thread(target=busy, daemon=True) for _ in range(args.connections - args.stalled)]
            for t in clients:
                t.start()
            for t in clients:
                t.join(timeout=30)
            os._exit(0 if busy_errors[0] == 0 else 1)
        time.sleep(1.5)
        stop[0] = time.time() + args.seconds
        health, lease, failed = [], [], 0
        while time.time() < stop[0]:
            for path, method, token, out in (("/healthz", "GET", None, health),
                                             ("/v1/workers/%s/lease" % worker, "POST", worker_token, lease)):
                t0 = time.time()
                try:
                    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
                    headers = {"Authorization": "Bearer " + token, "Content-Type": "application/json"} if token else {}
                    conn.request(method, path, "{}" if method == "POST" else None, headers)
                    conn.getresponse().read()
                    conn.close()
                    out.append(time.time() - t0)
                except Exception:
                    failed += 1
            time.sleep(0.05)
        _, status = os.waitpid(child, 0)
        busy_errors[0] = os.WEXITSTATUS(status)  # 1: some busy client saw an error
        for s in stalled:
            s.close()
        ms = lambda v: "%.1f" % (1000 * v)
        print("| %d | %d | %s / %s / %s | %s / %s / %s | %d | %s |" % (
            threads, keep_alive, ms(percentile(health, 0.5)), ms(percentile(health, 0.99)), ms(max(health or [float("nan")])),
            ms(percentile(lease, 0.5)), ms(percentile(lease, 0.99)), ms(max(lease or [float("nan")])), failed,
            "yes" if busy_errors[0] else "no"))
    finally:
        server.send_signal(signal.SIGTERM)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
        shutil.rmtree(root, ignore_errors=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bin")
    p.add_argument("--connections", type=int, default=500)
    p.add_argument("--stalled", type=int, default=64)
    p.add_argument("--seconds", type=float, default=10)
    p.add_argument("--configs", default="16:5,256:0")
    p.add_argument("--interval", type=float, default=1.0, help="seconds between a busy client's requests")
    args = p.parse_args()
    print("%d connections, %d stalled, %.0f s" % (args.connections, args.stalled, args.seconds))
    print("| --http-threads | --keep-alive s | /healthz ms (median / p99 / max) | lease ms (median / p99 / max) | "
          "probes failed | busy clients saw errors |")
    print("|---|---|---|---|---|---|")
    for c in args.configs.split(","):
        threads, keep_alive = c.split(":")
        run(args, int(threads), int(keep_alive))


if __name__ == "__main__":
    main()
