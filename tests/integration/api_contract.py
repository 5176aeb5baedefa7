#!/usr/bin/env python3
"""The HTTP API against its contract, proto/openapi.yaml, with requests generated from that file
(schemathesis, property-based; a python that has it runs this script):

1. `schemathesis run` with every check (status codes, Content-Type and bodies as documented, no 5xx, 405
   for undeclared methods, schema-valid requests accepted or refused for their meaning only (401, 403,
   404, 409, 410, 422), schema-violating ones refused), examples, coverage, fuzzing and stateful phases,
   a fixed seed and a bounded number of examples per operation.
2. Odd but accepted jobs never break monitoring: JobRequest bodies generated from the schema, each given
   the real bundle uploaded by the caller (so the server accepts them), are submitted; after each one
   /metrics, /readyz, /v1/queue, the job list and the job answer 200 with their documented types.

usage: api_contract.py URL ADMIN_TOKEN WORKER_TOKEN BUNDLE_JSON OPENAPI_YAML WORK_DIR [--examples N]
BUNDLE_JSON: {"scene": {"main": ..., "files": {...}}, "env": DIGEST} of uploaded assets.
Exit 0 when both hold; the report of every failure otherwise.
"""
import argparse, json, os, subprocess, sys, urllib.error, urllib.request


def call(url, token, method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url + path, data=data, method=method)
    req.add_header("Authorization", "Bearer " + token)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, r.headers.get("Content-Type", ""), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type", ""), e.read()


def run_schemathesis(a):
    config = os.path.join(a.work, "schemathesis.toml")
    with open(config, "w") as f:
        f.write('[auth.openapi.adminToken]\nbearer = "%s"\n[auth.openapi.workerToken]\nbearer = "%s"\n'
                # Answers that a schema-valid request may get for what it means, not its form.
                '[checks.positive_data_acceptance]\n'
                'expected-statuses = ["2xx", "401", "403", "404", "409", "410", "422"]\n'
                % (a.admin_token, a.worker_token))
    cmd = [sys.executable, "-m", "schemathesis.cli", "--config-file", config, "run", a.openapi, "--url", a.url,
           "--checks", "all", "--max-examples", str(a.examples), "--seed", "20261218", "--no-color",
           # An event stream answers for minutes by design (Farm.dashboard_in_a_browser reads it).
           "--exclude-path", "/v1/events"]
    print("running:", " ".join(cmd), flush=True)
    return subprocess.run(cmd, cwd=a.work).returncode


def odd_accepted_jobs(a):
    import schemathesis
    from hypothesis import HealthCheck, given, settings

    bundle = json.load(open(a.bundle))
    operation = schemathesis.openapi.from_path(a.openapi)["/v1/jobs"]["POST"]
    failures, accepted = [], []

    def check_monitoring(after):
        for path, kind in (("/metrics", "text/plain"), ("/readyz", "application/json"),
                           ("/v1/queue", "application/json"), ("/v1/jobs", "application/json")):
            status, ctype, body = call(a.url, a.admin_token, "GET", path)
            if status != 200 or not ctype.startswith(kind):
                failures.append("%s after %s: %d %s %s" % (path, after, status, ctype, body[:300]))
            elif kind == "application/json":
                json.loads(body)

    @settings(max_examples=a.examples, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(operation.as_strategy())
    def submit(case):
        body = dict(case.body) if isinstance(case.body, dict) else {}
        body["scene"], body["env"] = bundle["scene"], bundle["env"]
        status, ctype, answer = call(a.url, a.admin_token, "POST", "/v1/jobs", body)
        if status >= 500 or not ctype.startswith("application/json"):
            failures.append("POST /v1/jobs %s: %d %s %s" % (json.dumps(body)[:300], status, ctype, answer[:300]))
            return
        if status == 201:
            job = json.loads(answer)["id"]
            accepted.append(job)
            s, _, _ = call(a.url, a.admin_token, "GET", "/v1/jobs/" + job)
            if s != 200:
                failures.append("GET /v1/jobs/%s: %d" % (job, s))
            check_monitoring("job %s (%s)" % (job, json.dumps(body)[:200]))

    submit()
    print("odd jobs: %d accepted of %d generated" % (len(accepted), a.examples), flush=True)
    for f in failures:
        print("FAIL:", f)
    if len(accepted) == 0:
        print("FAIL: no generated job was accepted: the check would not test anything")
        return 1
    return 1 if failures else 0


def main():
    p = argparse.ArgumentParser()
    for name in ("url", "admin_token", "worker_token", "bundle", "openapi", "work"):
        p.add_argument(name)
    p.add_argument("--examples", type=int, default=30)
    a = p.parse_args()
    rc = run_schemathesis(a)
    rc_jobs = odd_accepted_jobs(a)
    sys.exit(1 if rc or rc_jobs else 0)


if __name__ == "__main__":
    main()
