"""The pipeline's calls over the API: submit a scene file and a map, wait with progress, download."""
import os
import time
from typing import Any, Callable, Dict, List, Optional

from .api import Api, ApiError, Json
from .bundle import scene_bundle, sha256_file

FINAL_STATES = ("completed", "failed", "canceled")


class JobFailed(Exception):
    """A job that ended failed or canceled; carries the job and the workers' messages."""

    def __init__(self, job: Json):
        self.job = job
        errors = job.get("errors") or []
        detail = "; ".join("%s on %s: %s" % (e.get("task"), e.get("worker"), e.get("message")) for e in errors[:5])
        super().__init__("job %s %s%s" % (job.get("id"), job.get("state"), ": " + detail if detail else ""))


class Client(Api):
    """Api plus submit / wait / download: what a pipeline tool or the Blender add-on needs."""

    def upload(self, path: str) -> str:
        """Uploads a file unless the server holds it already (content-addressed); returns its digest."""
        digest = sha256_file(path)
        if not self.head_asset(digest):
            with open(path, "rb") as f:
                self.put_asset(digest, f.read())
        return digest

    def submit(self, scene_path: str, env_path: str, **options: Any) -> Json:
        """Uploads the scene (a .gltf with its buffers and textures, or a .glb) and the map, then creates
        the job; options are JobRequest fields (width, height, spp, gi, frames, output, ...). Returns the
        created job ({"id": ...})."""
        files = {name: self.upload(local) for name, local in scene_bundle(scene_path).items()}
        request: Dict[str, Any] = {
            "scene": {"main": os.path.basename(scene_path), "files": files},
            "env": self.upload(env_path),
            "env_name": os.path.basename(env_path),
        }
        for key, value in options.items():
            if key in request:
                raise TypeError("submit: %s is set from the files, not an option" % key)
            if value is not None:
                request[key] = value
        return self.create_job(request)

    def wait(self, job_id: str, progress: Optional[Callable[[Json], None]] = None, poll_seconds: float = 1.0,
             timeout: Optional[float] = None) -> Json:
        """Polls the job until it ends; progress(job) after every poll. Returns the completed job; raises
        JobFailed when it failed or was canceled, TimeoutError after `timeout` seconds."""
        start = time.monotonic()
        while True:
            job = self.get_job(job_id)
            if progress:
                progress(job)
            if job.get("state") == "completed":
                return job
            if job.get("state") in FINAL_STATES:
                raise JobFailed(job)
            if timeout is not None and time.monotonic() - start > timeout:
                raise TimeoutError("job %s still %s after %.0f s" % (job_id, job.get("state"), timeout))
            time.sleep(poll_seconds)

    def download(self, job_id: str, path: str, frame: Optional[int] = None) -> str:
        """Writes the job's assembled EXR (a still, or one frame of a range) to path, making its folder."""
        data = self.get_job_image(job_id) if frame is None else self.get_job_frame_image(job_id, frame)
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        tmp = path + ".part"
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)  # never a half-written image under the name
        return path

    def download_frames(self, job_id: str, pattern: str) -> List[str]:
        """Every assembled frame of a range job to pattern % frame (e.g. "out/shot.%04d.exr")."""
        job = self.get_job(job_id)
        return [self.download(job_id, pattern % f["frame"], f["frame"]) for f in job.get("frames") or []
                if f.get("state") == "completed"]


def progress_fraction(job: Json) -> float:
    """0..1: learning counts as the first tenth when the job learns, then converged pixels."""
    pixels = job.get("pixels_total") or 0
    rendered = (job.get("pixels_converged") or 0) / pixels if pixels else 0.0
    learn = job.get("learn_progress")
    if learn is None:
        return rendered
    return 0.1 * min(1.0, learn) + 0.9 * rendered


__all__ = ["Client", "JobFailed", "ApiError", "progress_fraction"]
