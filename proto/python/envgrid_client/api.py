"""One call per operation of the envgrid HTTP API (proto/openapi.yaml), over the standard library.

Every operation of the contract is a method named after its operationId in snake case; path parameters
are positional, query parameters keywords. JSON answers come back as dicts, files as bytes. Any answer
outside 2xx raises ApiError carrying the server's own message (its `{"error": ...}` body). OPERATIONS
lists method and path for each operation; tests/integration/test_python_client.py checks it, and the
methods' signatures, against the contract.
"""
import json
import urllib.error
import urllib.parse
import urllib.request
from typing import Any, Dict, Iterator, Optional, Tuple

# operationId -> (HTTP method, path template): the contract's operations, checked against it in a test.
OPERATIONS: Dict[str, Tuple[str, str]] = {
    "healthz": ("GET", "/healthz"),
    "openapi": ("GET", "/v1/openapi.yaml"),
    "readyz": ("GET", "/readyz"),
    "metrics": ("GET", "/metrics"),
    "queue": ("GET", "/v1/queue"),
    "authCheck": ("GET", "/v1/auth/check"),
    "headAsset": ("HEAD", "/v1/assets/{digest}"),
    "getAsset": ("GET", "/v1/assets/{digest}"),
    "putAsset": ("PUT", "/v1/assets/{digest}"),
    "createJob": ("POST", "/v1/jobs"),
    "listJobs": ("GET", "/v1/jobs"),
    "getJob": ("GET", "/v1/jobs/{id}"),
    "deleteJob": ("DELETE", "/v1/jobs/{id}"),
    "dashboard": ("GET", "/"),
    "dashboardFile": ("GET", "/dashboard/{name}"),
    "events": ("GET", "/v1/events"),
    "pauseJob": ("POST", "/v1/jobs/{id}/pause"),
    "resumeJob": ("POST", "/v1/jobs/{id}/resume"),
    "requeueFailed": ("POST", "/v1/jobs/{id}/requeue-failed"),
    "jobTasks": ("GET", "/v1/jobs/{id}/tasks"),
    "listWorkers": ("GET", "/v1/workers"),
    "removeWorker": ("DELETE", "/v1/workers/{id}"),
    "cancelJob": ("POST", "/v1/jobs/{id}/cancel"),
    "getJobImage": ("GET", "/v1/jobs/{id}/image.exr"),
    "getJobFrameImage": ("GET", "/v1/jobs/{id}/frames/{frame}/image.exr"),
    "getJobPreview": ("GET", "/v1/jobs/{id}/preview.png"),
    "registerWorker": ("POST", "/v1/workers/register"),
    "leaseTask": ("POST", "/v1/workers/{id}/lease"),
    "drainWorker": ("POST", "/v1/workers/{id}/drain"),
    "heartbeatTask": ("POST", "/v1/tasks/{id}/heartbeat"),
    "completeTask": ("POST", "/v1/tasks/{id}/complete"),
    "failTask": ("POST", "/v1/tasks/{id}/fail"),
}

Json = Dict[str, Any]


class ApiError(Exception):
    """An answer outside 2xx (or no answer): the server's message, its status and what was asked."""

    def __init__(self, status: int, message: str, method: str, path: str, body: bytes = b""):
        self.status, self.message, self.method, self.path, self.body = status, message, method, path, body
        where = "%s %s" % (method, path)
        super().__init__("%s: %s (HTTP %d)" % (where, message, status) if status else "%s: %s" % (where, message))


def _message_of(raw: bytes, reason: str) -> str:
    try:
        body = json.loads(raw)
        if isinstance(body, dict) and isinstance(body.get("error"), str):
            return body["error"]
    except ValueError:
        pass
    text = raw.decode("utf-8", "replace").strip()
    return text[:500] if text else reason


class Api:
    """The HTTP contract, one method per operation. token: the admin token (jobs, assets, dashboard API)
    or a worker token (the worker protocol, assets)."""

    def __init__(self, url: str, token: Optional[str] = None, timeout: float = 60.0):
        if not url.startswith(("http://", "https://")):
            raise ValueError("server URL %r must start with http:// or https://" % url)
        self.url, self.token, self.timeout = url.rstrip("/"), token, timeout

    # --- transport -------------------------------------------------------------------------------
    def _open(self, operation: str, path_params: Tuple = (), query: Optional[Dict[str, Any]] = None,
              body: Optional[bytes] = None, content_type: Optional[str] = None, timeout: Optional[float] = None):
        method, template = OPERATIONS[operation]
        names = [part[1:-1] for part in template.split("/") if part.startswith("{")]
        if len(names) != len(path_params):
            raise TypeError("%s takes path parameters %s" % (operation, names))
        path = template
        for name, value in zip(names, path_params):
            path = path.replace("{%s}" % name, urllib.parse.quote(str(value), safe=""))
        q = {k: v for k, v in (query or {}).items() if v is not None}
        url = self.url + path + ("?" + urllib.parse.urlencode(q) if q else "")
        req = urllib.request.Request(url, data=body, method=method)
        if self.token:
            req.add_header("Authorization", "Bearer " + self.token)
        if body is not None:
            req.add_header("Content-Type", content_type or "application/json")
        try:
            return urllib.request.urlopen(req, timeout=timeout or self.timeout)
        except urllib.error.HTTPError as e:
            raw = e.read()
            raise ApiError(e.code, _message_of(raw, e.reason), method, path, raw) from None
        except (urllib.error.URLError, OSError) as e:
            reason = getattr(e, "reason", e)
            raise ApiError(0, "server %s not answering (%s)" % (self.url, reason), method, path) from None

    def _call(self, operation: str, *path_params, query=None, body=None, content_type=None) -> Tuple[int, bytes]:
        with self._open(operation, path_params, query, body, content_type) as response:
            return response.status, response.read()

    def _json(self, operation: str, *path_params, query=None, payload: Optional[Json] = None, body=None,
              content_type=None) -> Json:
        """A JSON answer ({} when empty); the request is payload as JSON, or body as it is."""
        if payload is not None:
            body = json.dumps(payload).encode()
        raw = self._call(operation, *path_params, query=query, body=body, content_type=content_type)[1]
        return json.loads(raw) if raw else {}

    # --- service ---------------------------------------------------------------------------------
    def healthz(self) -> str:
        return self._call("healthz")[1].decode()

    def openapi(self) -> str:
        return self._call("openapi")[1].decode()

    def readyz(self) -> Json:
        return self._json("readyz")

    def metrics(self) -> str:
        return self._call("metrics")[1].decode()

    def queue(self) -> Json:
        return self._json("queue")

    def auth_check(self) -> bool:
        """True when the token is accepted; an ApiError (401) when it is not."""
        return self._call("authCheck")[0] == 204

    # --- assets ----------------------------------------------------------------------------------
    def head_asset(self, digest: str) -> bool:
        """Whether the server holds the asset (False on 404)."""
        try:
            self._call("headAsset", digest)
            return True
        except ApiError as e:
            if e.status == 404:
                return False
            raise

    def get_asset(self, digest: str) -> bytes:
        return self._call("getAsset", digest)[1]

    def put_asset(self, digest: str, data: bytes) -> Json:
        return self._json("putAsset", digest, body=data, content_type="application/octet-stream")

    # --- jobs ------------------------------------------------------------------------------------
    def create_job(self, request: Json) -> Json:
        return self._json("createJob", payload=request)

    def list_jobs(self) -> Json:
        return self._json("listJobs")

    def get_job(self, id: str) -> Json:
        return self._json("getJob", id)

    def delete_job(self, id: str) -> Json:
        return self._json("deleteJob", id)

    def pause_job(self, id: str) -> Json:
        return self._json("pauseJob", id)

    def resume_job(self, id: str) -> Json:
        return self._json("resumeJob", id)

    def requeue_failed(self, id: str) -> Json:
        return self._json("requeueFailed", id)

    def cancel_job(self, id: str) -> Json:
        return self._json("cancelJob", id)

    def job_tasks(self, id: str, frame: Optional[int] = None) -> Json:
        return self._json("jobTasks", id, query={"frame": frame})

    def get_job_image(self, id: str) -> bytes:
        return self._call("getJobImage", id)[1]

    def get_job_frame_image(self, id: str, frame: int) -> bytes:
        return self._call("getJobFrameImage", id, frame)[1]

    def get_job_preview(self, id: str, exposure: Optional[float] = None, frame: Optional[int] = None,
                        width: Optional[int] = None) -> bytes:
        return self._call("getJobPreview", id, query={"exposure": exposure, "frame": frame, "width": width})[1]

    # --- workers (admin) -------------------------------------------------------------------------
    def list_workers(self) -> Json:
        return self._json("listWorkers")

    def remove_worker(self, id: str) -> Json:
        return self._json("removeWorker", id)

    def drain_worker(self, id: str) -> Json:
        return self._json("drainWorker", id)

    # --- dashboard -------------------------------------------------------------------------------
    def dashboard(self) -> str:
        return self._call("dashboard")[1].decode()

    def dashboard_file(self, name: str) -> str:
        return self._call("dashboardFile", name)[1].decode()

    def events(self, max_seconds: Optional[float] = None) -> Iterator[Tuple[str, Json]]:
        """The live state as (event, data) pairs: first ("state", whole state), then ("changes", ...)
        once a second while anything changed; ends when the server closes the stream."""
        with self._open("events", (), {"max_seconds": max_seconds},
                        timeout=(max_seconds or 600) + self.timeout) as response:
            event, data = "message", []
            for raw in response:
                line = raw.decode("utf-8").rstrip("\r\n")
                if not line:
                    if data:
                        yield event, json.loads("\n".join(data))
                    event, data = "message", []
                elif line.startswith(":"):
                    continue  # a keep-alive comment
                elif line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].lstrip())

    # --- the worker protocol (a worker token) ----------------------------------------------------
    def register_worker(self, request: Json) -> Json:
        return self._json("registerWorker", payload=request)

    def lease_task(self, id: str, request: Json) -> Optional[Json]:
        """The leased task, or None when there is none now (204)."""
        status, raw = self._call("leaseTask", id, body=json.dumps(request).encode())
        return json.loads(raw) if status == 200 and raw else None

    def heartbeat_task(self, id: str, request: Json) -> Json:
        return self._json("heartbeatTask", id, payload=request)

    def complete_task(self, id: str, request: Json) -> Json:
        return self._json("completeTask", id, payload=request)

    def fail_task(self, id: str, request: Json) -> Json:
        return self._json("failTask", id, payload=request)
