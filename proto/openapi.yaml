openapi: 3.0.3
info:
  title: envgrid-server HTTP API
  version: "1"
  description: |
    Render-farm API of envgrid-server. Bodies are JSON unless stated. Digests are SHA-256 values
    written as 64 lowercase hex characters. Errors are JSON `{"error": "..."}`; the message names the
    field or problem.

    Every answer is the one documented here, JSON errors included (unknown paths 404, a method a path
    does not have 405 with `Allow`); what the schemas refuse is 400 and what they admit but cannot be
    done is 422. tests/integration/api_contract.py checks it with requests generated from this file.

    Tokens: `adminToken` (client/admin scope, read from DIR/admin.token) and `workerToken` (worker
    scope, read from DIR/worker.token), sent as `Authorization: Bearer <token>`.

    Lease rules: a lease lasts 60 s by default and is renewed by heartbeats, sent every 10 s. An
    expired lease returns the task to the queue. A task that fails on 3 different workers fails (the
    messages are kept in `Job.errors`). A worker that failed 3 tasks of a job is not leased that job's
    tasks again.
servers:
  - url: http://localhost:8080
    description: envgrid-server (address is configurable)
tags:
  - name: health
  - name: assets
  - name: jobs
  - name: workers
  - name: tasks
  - name: dashboard

paths:
  /healthz:
    get:
      tags: [health]
      operationId: healthz
      summary: Liveness.
      security: []
      responses:
        "200":
          description: The process is alive.
          content:
            text/plain:
              schema:
                type: string
                enum: [ok]

  /v1/openapi.yaml:
    get:
      tags: [health]
      operationId: openapi
      summary: This contract, as the server was built with it.
      security: []
      responses:
        "200":
          description: The OpenAPI document (a YAML mapping).
          content:
            application/yaml:
              schema:
                type: object
                required: [openapi, info, paths]

  /readyz:
    get:
      tags: [health]
      operationId: readyz
      summary: Readiness.
      security: []
      responses:
        "200":
          description: Ready to serve.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Ready"
        "503":
          description: Not ready; `reason` says why.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Ready"

  /metrics:
    get:
      tags: [health]
      operationId: metrics
      summary: Prometheus metrics.
      description: |
        Prometheus text exposition format. Series: `envgrid_jobs{state}`, `envgrid_tasks{state}`,
        `envgrid_workers`, `envgrid_lease_expiries_total`, `envgrid_bytes_served_total`,
        `envgrid_grid_cache_hits_total`, `envgrid_database_bytes`, `envgrid_assets_bytes`,
        `envgrid_assets_count` (the asset store, re-measured at most every 30 s) and
        `envgrid_state_free_bytes` (free space of the state folder's file system).
      security: []
      responses:
        "200":
          description: Metrics.
          content:
            text/plain:
              schema:
                type: string

  /v1/queue:
    get:
      tags: [health]
      operationId: queue
      summary: Queue depth, for autoscalers.
      description: |
        The work waiting and running, e.g. for KEDA's metrics-api scaler or a script that starts and
        stops workers: scale on `tasks_queued + tasks_blocked + tasks_running`.
      security: []
      responses:
        "200":
          description: Counts now.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Queue"

  /v1/auth/check:
    get:
      tags: [health]
      operationId: authCheck
      summary: Whether the bearer token is valid (admin or worker).
      description: |
        For a reverse proxy that serves cached assets itself and asks the server only whether the
        client may have them (nginx's auth_request, deploy/nginx/envgrid.conf): no body either way.
      security:
        - adminToken: []
        - workerToken: []
      responses:
        "204":
          description: The token is the admin's or the workers'.
        "401":
          $ref: "#/components/responses/Unauthorized"

  /v1/assets/{digest}:
    parameters:
      - $ref: "#/components/parameters/DigestPath"
    head:
      tags: [assets]
      operationId: headAsset
      summary: Whether an asset is stored, and its size.
      security:
        - adminToken: []
        - workerToken: []
      responses:
        "200":
          description: Stored.
          headers:
            Content-Length:
              description: Asset size in bytes.
              schema:
                type: integer
                format: int64
                minimum: 0
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          description: Not stored (no body).
    get:
      tags: [assets]
      operationId: getAsset
      summary: Download an asset.
      security:
        - adminToken: []
        - workerToken: []
      responses:
        "200":
          description: The asset bytes.
          headers:
            ETag:
              description: The asset digest.
              schema:
                type: string
            Content-Length:
              schema:
                type: integer
                format: int64
                minimum: 0
          content:
            application/octet-stream:
              schema:
                type: string
                format: binary
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
    put:
      tags: [assets]
      operationId: putAsset
      summary: Upload an asset under its digest.
      description: |
        Content-addressed and idempotent: the SHA-256 of the body must equal the path digest.
        Maximum body size is configurable (default 1 GiB).
      security:
        - adminToken: []
        - workerToken: []
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema:
              type: string
              format: binary
      responses:
        "201":
          description: Stored.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/AssetPut"
        "200":
          description: Already present; nothing changed.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/AssetPut"
        "400":
          description: The upload ended before its body was complete.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "422":
          description: The body's SHA-256 differs from the path digest (nothing is stored).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "413":
          description: Body larger than the configured maximum.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "500":
          description: The server could not write the asset (the error names the cause).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "507":
          description: The server's state folder is full or below its free-space reserve (--min-free-bytes); nothing was stored. Retry once space is freed.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/jobs:
    post:
      tags: [jobs]
      operationId: createJob
      summary: Submit a render job.
      security:
        - adminToken: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/JobRequest"
      responses:
        "201":
          description: Job created (state `queued`).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Job"
        "400":
          description: Invalid request; the message names the field (unknown field, wrong type, out of range).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "422":
          description: |
            A request the schema admits that cannot be carried out (the message names the field): a
            `scene.files` path that leaves the bundle (`..`, absolute, a URL), `scene.main` not among the
            files or not a .gltf/.glb, an `env_name` with a folder, a tile or grid count over 4096, a frame
            range out of order or over 100 000 frames; a bundle the .gltf references a file outside of or
            a missing file; a scene animation the loader refuses (animation, channel and reason); more
            than 1 000 000 tile tasks (frames x tiles).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
    get:
      tags: [jobs]
      operationId: listJobs
      summary: List jobs.
      security:
        - adminToken: []
      responses:
        "200":
          description: All jobs.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/JobList"
        "401":
          $ref: "#/components/responses/Unauthorized"

  /v1/jobs/{id}:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: getJob
      summary: Get one job.
      security:
        - adminToken: []
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Job"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"

    delete:
      tags: [jobs]
      operationId: deleteJob
      summary: Delete an ended job (completed, failed, canceled) with its frames and tasks.
      description: Its assets stay until retention (`--retention-days`) finds nothing else uses them.
      security:
        - adminToken: []
      responses:
        "200":
          description: Deleted.
          content:
            application/json:
              schema:
                type: object
                required: [job_id, deleted]
                properties:
                  job_id:
                    type: string
                  deleted:
                    type: boolean
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: The job is not in a state that allows it (the message says which).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /:
    get:
      tags: [dashboard]
      operationId: dashboard
      summary: The dashboard page (built into the server; it asks for the admin token and sends it in headers).
      security: []
      responses:
        "200":
          description: The page.
          content:
            text/html:
              schema:
                type: string

  /dashboard/{name}:
    parameters:
      - name: name
        in: path
        required: true
        schema:
          type: string
          minLength: 1
    get:
      tags: [dashboard]
      operationId: dashboardFile
      summary: One of the dashboard's files (index.html, app.js, style.css).
      security: []
      responses:
        "200":
          description: The file.
          content:
            text/html:
              schema:
                type: string
            text/javascript:
              schema:
                type: string
            text/css:
              schema:
                type: string
        "404":
          $ref: "#/components/responses/NotFound"

  /v1/events:
    get:
      tags: [dashboard]
      operationId: events
      summary: Live state as Server-Sent Events.
      description: |
        First an event `state` whose data is the whole state, `{"version": n, "jobs": [Job], "workers":
        [Worker]}` (jobs in submission order; each Job without its `frames` list, which
        GET /v1/jobs/{id} has). Then, once a second, an event `changes` with only what
        changed since the stream's previous event: `{"version": n, "jobs": [Job], "workers": [Worker],
        "removed_jobs": [id], "removed_workers": [id]}` (a listed row replaces the one with its id, or
        is new and comes last), or an SSE comment line when nothing changed. A worker's
        `seconds_since_seen` alone does not make it changed: clients age the value they have. A stream
        that falls too far behind is sent `state` again. The stream ends after `max_seconds` (each
        stream holds one connection thread); clients reconnect.
      security:
        - adminToken: []
      parameters:
        - name: max_seconds
          in: query
          schema:
            type: number
            minimum: 1
            maximum: 3600
            default: 600
      responses:
        "200":
          description: The event stream.
          content:
            text/event-stream:
              schema:
                type: string
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"

  /v1/jobs/{id}/pause:
    parameters:
      - $ref: "#/components/parameters/JobId"
    post:
      tags: [jobs]
      operationId: pauseJob
      summary: Pause a job - no new task of it is leased; tasks running finish.
      security:
        - adminToken: []
      responses:
        "200":
          description: Paused (`paused` true).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Job"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: The job is not in a state that allows it (the message says which).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/jobs/{id}/resume:
    parameters:
      - $ref: "#/components/parameters/JobId"
    post:
      tags: [jobs]
      operationId: resumeJob
      summary: Resume a paused job.
      security:
        - adminToken: []
      responses:
        "200":
          description: Resumed (`paused` false).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Job"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: The job is not in a state that allows it (the message says which).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/jobs/{id}/requeue-failed:
    parameters:
      - $ref: "#/components/parameters/JobId"
    post:
      tags: [jobs]
      operationId: requeueFailed
      summary: Queue a job's failed tasks again.
      description: |
        Every failed frame is active again, and the job with it. Its tasks that failed on 3 workers, and
        those canceled with the frame, go back to the queue with their failure history cleared: tiles
        are queued when the frame has its grid (or needs none), and wait for it otherwise; a frame whose
        learning failed learns again from the rounds already done (the same grid as an unbroken run).
        tasks_requeued counts the tasks that moved; a job without failed frames is left as it is (0).
      security:
        - adminToken: []
      responses:
        "200":
          description: Requeued.
          content:
            application/json:
              schema:
                type: object
                required: [job_id, tasks_requeued, job]
                properties:
                  job_id:
                    type: string
                  tasks_requeued:
                    type: integer
                    minimum: 0
                  job:
                    $ref: "#/components/schemas/Job"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: The job is not in a state that allows it (the message says which).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/jobs/{id}/tasks:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: jobTasks
      summary: One frame's tasks (the dashboard's tile map).
      security:
        - adminToken: []
      parameters:
        - name: frame
          in: query
          description: The frame (default - the job's first).
          schema:
            type: integer
            minimum: 0
            maximum: 99999999
      responses:
        "200":
          description: The tasks in order.
          content:
            application/json:
              schema:
                type: object
                required: [job_id, frame, tasks]
                properties:
                  job_id:
                    type: string
                  frame:
                    type: integer
                  tasks:
                    type: array
                    items:
                      type: object
                      required: [id, kind, state, worker_id, seconds, progress, attempts]
                      properties:
                        id:
                          type: string
                        kind:
                          type: string
                          enum: [learn_part, learn, tile]
                        state:
                          type: string
                          enum: [blocked, queued, leased, done, failed, canceled]
                        worker_id:
                          type: string
                          nullable: true
                        seconds:
                          type: number
                        progress:
                          type: number
                        attempts:
                          type: integer
                          description: Failures so far.
                        failures:
                          type: array
                          description: Present when attempts > 0 - who failed the task and why, oldest first.
                          items:
                            type: object
                            required: [worker_id, message, at]
                            properties:
                              worker_id:
                                type: string
                              message:
                                type: string
                              at:
                                type: string
                                format: date-time
                        seconds_since_heartbeat:
                          type: number
                          description: Leased tasks - seconds since the worker last renewed the lease.
                        rect:
                          $ref: "#/components/schemas/Rect"
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"

  /v1/workers:
    get:
      tags: [workers]
      operationId: listWorkers
      summary: Every registered worker.
      security:
        - adminToken: []
      responses:
        "200":
          description: The workers, oldest first.
          content:
            application/json:
              schema:
                type: object
                required: [workers]
                properties:
                  workers:
                    type: array
                    items:
                      $ref: "#/components/schemas/Worker"
        "401":
          $ref: "#/components/responses/Unauthorized"

  /v1/workers/{id}:
    parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
    delete:
      tags: [workers]
      operationId: removeWorker
      summary: Forget a worker; its leased task goes back to the queue now.
      description: If it asks for work again it is told it is not registered (403).
      security:
        - adminToken: []
      responses:
        "200":
          description: Removed.
          content:
            application/json:
              schema:
                type: object
                required: [worker_id, removed, tasks_requeued]
                properties:
                  worker_id:
                    type: string
                  removed:
                    type: boolean
                  tasks_requeued:
                    type: integer
                    minimum: 0
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"

  /v1/jobs/{id}/cancel:
    parameters:
      - $ref: "#/components/parameters/JobId"
    post:
      tags: [jobs]
      operationId: cancelJob
      summary: Cancel a job.
      description: Leased tasks of the job get 410 on their next heartbeat.
      security:
        - adminToken: []
      responses:
        "200":
          description: The job, now `canceled`.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Job"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: Already finished (completed, failed or canceled).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/jobs/{id}/image.exr:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: getJobImage
      summary: The assembled image.
      security:
        - adminToken: []
      responses:
        "200":
          description: OpenEXR, float RGBA.
          content:
            image/x-exr:
              schema:
                type: string
                format: binary
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: The job has not completed, or it renders a frame range (use /v1/jobs/{id}/frames/{n}/image.exr).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/jobs/{id}/frames/{frame}/image.exr:
    parameters:
      - $ref: "#/components/parameters/JobId"
      - name: frame
        in: path
        required: true
        schema:
          type: integer
          minimum: 0
    get:
      tags: [jobs]
      operationId: getJobFrameImage
      summary: One frame's assembled image (a still job's only frame is 0).
      security:
        - adminToken: []
      responses:
        "200":
          description: OpenEXR, float RGBA, with envgrid:frame, envgrid:fps and envgrid:time.
          content:
            image/x-exr:
              schema:
                type: string
                format: binary
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: The frame has not completed.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/jobs/{id}/preview.png:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: getJobPreview
      summary: Preview of the tiles received so far.
      security:
        - adminToken: []
      parameters:
        - name: exposure
          in: query
          required: false
          description: Exposure adjustment in stops.
          schema:
            type: number
            default: 0
        - name: frame
          in: query
          required: false
          description: The frame of a range job (default its first).
          schema:
            type: integer
            minimum: 0
        - name: width
          in: query
          required: false
          description: |
            A thumbnail this many pixels wide (the height in proportion; each pixel the mean of those it
            covers); at or above the frame's width, or absent, the frame's own size.
          schema:
            type: integer
            minimum: 1
            maximum: 65536
      responses:
        "200":
          description: |
            PNG; grows as tiles arrive. The last one made for each job, frame, width and exposure is
            kept until another tile is in, so browsers following a job share one.
          content:
            image/png:
              schema:
                type: string
                format: binary
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"

  /v1/workers/register:
    post:
      tags: [workers]
      operationId: registerWorker
      summary: Register a worker.
      security:
        - workerToken: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/RegisterRequest"
      responses:
        "200":
          description: Registered.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/RegisterResponse"
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"

  /v1/workers/{id}/lease:
    parameters:
      - name: id
        in: path
        required: true
        description: Worker id from registration.
        schema:
          type: string
          minLength: 1
    post:
      tags: [workers]
      operationId: leaseTask
      summary: Lease the next task.
      description: |
        The lease lasts `lease_seconds` (60 s by default) and is renewed by heartbeats every 10 s; an
        expired lease returns the task to the queue. A worker that failed 3 tasks of a job is not
        leased that job's tasks again.
      security:
        - workerToken: []
      requestBody:
        required: false
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/LeaseRequest"
      responses:
        "200":
          description: A task.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Task"
        "204":
          description: No work.
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "403":
          description: Worker unknown.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "410":
          description: The worker is draining (`POST /v1/workers/{id}/drain`); it gets no new task and should exit.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/workers/{id}/drain:
    parameters:
      - name: id
        in: path
        required: true
        description: Worker id from registration.
        schema:
          type: string
          minLength: 1
    post:
      tags: [workers]
      operationId: drainWorker
      summary: Drain a worker.
      description: |
        The worker finishes and uploads the task it holds, then its next lease request answers 410 and
        `envgrid-worker work` exits 0. (SIGTERM on the worker does the same from its side.)
      security:
        - adminToken: []
      responses:
        "200":
          description: Draining.
          content:
            application/json:
              schema:
                type: object
                required: [worker_id, draining]
                properties:
                  worker_id:
                    type: string
                  draining:
                    type: boolean
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          description: Worker unknown.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/tasks/{id}/heartbeat:
    parameters:
      - $ref: "#/components/parameters/TaskId"
    post:
      tags: [tasks]
      operationId: heartbeatTask
      summary: Renew a lease and report progress.
      description: Send every 10 s; each heartbeat renews the lease for `lease_seconds`.
      security:
        - workerToken: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/HeartbeatRequest"
      responses:
        "200":
          description: Lease renewed.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/HeartbeatResponse"
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: Lease lost (it expired and the task was re-leased); stop work.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "410":
          description: The job was canceled; stop work.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/tasks/{id}/complete:
    parameters:
      - $ref: "#/components/parameters/TaskId"
    post:
      tags: [tasks]
      operationId: completeTask
      summary: Report a task's result.
      description: |
        `result` is the digest of an uploaded asset: a tile result (proto/tile_result.md) for `tile`
        tasks, a learning part (proto/learn_part.md) for `learn_part` tasks, a light-grid blob
        (proto/lightgrid_blob.md) for `learn` tasks. Completing again with
        the stored result, on a stale lease or not, is 200 and changes nothing.
      security:
        - workerToken: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/CompleteRequest"
      responses:
        "200":
          description: Accepted, or a duplicate of the stored result (no change).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Ack"
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "409":
          description: Stale lease and a result different from the stored one (logged as nondeterminism).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"
        "422":
          description: Result not uploaded, or malformed (fails format validation).
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Error"

  /v1/tasks/{id}/fail:
    parameters:
      - $ref: "#/components/parameters/TaskId"
    post:
      tags: [tasks]
      operationId: failTask
      summary: Report that a task failed on this worker.
      description: |
        The task returns to the queue. A task that fails on 3 different workers fails, with the
        messages kept in `Job.errors`; a worker that failed 3 tasks of a job is not leased that
        job's tasks again.
      security:
        - workerToken: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/FailRequest"
      responses:
        "200":
          description: Recorded.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Ack"
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"

components:
  securitySchemes:
    adminToken:
      type: http
      scheme: bearer
      description: Client/admin scope; the token in DIR/admin.token.
    workerToken:
      type: http
      scheme: bearer
      description: Worker scope; the token in DIR/worker.token.

  parameters:
    DigestPath:
      name: digest
      in: path
      required: true
      description: SHA-256 of the asset, 64 lowercase hex.
      schema:
        $ref: "#/components/schemas/Digest"
    JobId:
      name: id
      in: path
      required: true
      description: Job id.
      schema:
        type: string
        minLength: 1
    TaskId:
      name: id
      in: path
      required: true
      description: Task id.
      schema:
        type: string
        minLength: 1

  responses:
    BadRequest:
      description: Invalid request; the message names the field or problem.
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/Error"
    Unauthorized:
      description: Missing or invalid bearer token, or a token of the wrong scope.
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/Error"
    NotFound:
      description: Not found.
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/Error"

  schemas:
    Error:
      type: object
      required: [error]
      properties:
        error:
          type: string
          description: Message naming the field or problem.

    Digest:
      type: string
      description: SHA-256, 64 lowercase hex characters.
      pattern: "^[0-9a-f]{64}$"
      minLength: 64
      maxLength: 64

    NullableDigest:
      type: string
      nullable: true
      description: SHA-256, 64 lowercase hex characters, or null.
      pattern: "^[0-9a-f]{64}$"
      minLength: 64
      maxLength: 64

    Ready:
      type: object
      required: [ready]
      properties:
        ready:
          type: boolean
        reason:
          type: string
          description: Why not ready (present when `ready` is false).

    Queue:
      type: object
      required: [tasks_queued, tasks_blocked, tasks_running, jobs_active, workers]
      properties:
        tasks_queued:
          type: integer
          description: Tasks waiting for a worker.
        tasks_blocked:
          type: integer
          description: Tasks waiting for an earlier one (learning rounds, the merge, tiles before the grid).
        tasks_running:
          type: integer
          description: Tasks leased to a worker.
        jobs_active:
          type: integer
          description: Jobs queued, learning, rendering or assembling.
        workers:
          type: integer
          description: Workers seen in the last 120 s.

    AssetPut:
      type: object
      required: [stored]
      properties:
        digest:
          $ref: "#/components/schemas/Digest"
        size:
          type: integer
          format: int64
          minimum: 0
          description: Size in bytes.
        stored:
          type: boolean
          description: true when this request stored the asset (201), false when it was already present (200).

    Ack:
      type: object
      description: Acknowledgement; clients rely only on the status code.

    Vec3:
      type: array
      minItems: 3
      maxItems: 3
      items:
        type: number

    Scene:
      type: object
      additionalProperties: false
      required: [main, files]
      properties:
        main:
          type: string
          minLength: 1
          description: File name of the .gltf/.glb inside the bundle (a key of `files`).
        files:
          type: object
          description: Relative path inside the bundle -> asset digest.
          minProperties: 1
          maxProperties: 10000
          additionalProperties:
            $ref: "#/components/schemas/Digest"

    JobRequest:
      type: object
      additionalProperties: false
      required: [scene, env]
      description: |
        What the schema refuses is answered 400. A request the schema admits that cannot be carried out
        (a bundle path that leaves the bundle, `scene.main` not among `scene.files`, a tile or grid count
        over 4096, a frame range out of order or over 100000 frames, a file the scene references missing
        from the bundle, a refused animation channel) is answered 422.
      not:
        anyOf:
          - required: [frame, time]
          - required: [frames, frame]
          - required: [frames, time]
      properties:
        scene:
          $ref: "#/components/schemas/Scene"
        env:
          $ref: "#/components/schemas/Digest"
        env_name:
          type: string
          minLength: 1
          maxLength: 256
          description: File name of the environment map on the workers (a plain name, no folder; 422 otherwise).
        camera:
          description: Camera of the scene, by name or index.
          oneOf:
            - type: string
              minLength: 1
              maxLength: 256
            - type: integer
              minimum: 0
        look_from:
          $ref: "#/components/schemas/Vec3"
        look_at:
          $ref: "#/components/schemas/Vec3"
        fov:
          type: number
          minimum: 0.01
          maximum: 179
          default: 50
          description: Vertical field of view in degrees.
        width:
          type: integer
          minimum: 1
          maximum: 16384
          default: 640
        height:
          type: integer
          minimum: 1
          maximum: 16384
          default: 480
        spp:
          type: integer
          minimum: 1
          maximum: 1048576
          default: 16
          description: Samples per pixel; with `noise_threshold`, the most a pixel takes.
        noise_threshold:
          type: number
          minimum: 0.000001
          maximum: 1
          description: >-
            Per-pixel adaptive sampling: a pilot of `min_spp` samples per pixel (not part of its value)
            estimates its relative variance, and the pixel takes the samples that bring its relative
            standard error to about this, at most `spp`; the value stays unbiased. Absent: every pixel
            takes `spp`.
        min_spp:
          type: integer
          minimum: 0
          maximum: 1048576
          default: 0
          description: >-
            With `noise_threshold`: each pixel's pilot, and the fewest samples its value takes (0: spp / 8,
            at least 8). At most `spp`.
        max_depth:
          type: integer
          minimum: 0
          maximum: 1024
          default: 8
        seed:
          type: integer
          format: int64
          minimum: 0
          default: 0
        sampler:
          type: string
          enum: [classic, adaptive]
          default: adaptive
        tiles:
          type: string
          pattern: "^[1-9][0-9]*x[1-9][0-9]*$"
          maxLength: 256
          default: 32x16
          description: Environment tiles, "UxV", each count 1..4096.
        grid:
          type: string
          pattern: "^[1-9][0-9]*x[1-9][0-9]*$"
          maxLength: 256
          default: 100x50
          description: Light-grid cells, "XxY", each count 1..4096.
        learn_paths:
          type: integer
          format: int64
          minimum: 1
          maximum: 10000000000
          description: Prepass camera paths, the budget (the CLI's --lc-paths or --learn-paths), feeding the light grid and, with gi = lightcache or auto, the light cache. Absent = 5 % of width x height x spp, clamped to [16384, 1000000]. Learned in 8 rounds; with gi = brute learning stops after a round that changed the cells' distributions by less than 0.05.
        gi:
          type: string
          enum: [brute, lightcache, auto]
          default: auto
          description: Secondary GI. brute traces every bounce; lightcache answers the bounces after the first from the prepass's light cache (shipped inside the light-grid blob); auto runs the light-cache prepass and keeps the cache only where it is expected to answer at least 0.4 of the render's samples (enclosed scenes; open ones stay brute), recording the choice and why in the blob, the log and the EXR (envgrid:giChosen, envgrid:giReason).
        prepass_samples:
          type: string
          enum: [counted, discarded]
          default: counted
          description: The prepass's camera paths (learning and the light cache trace them through the image's pixels). counted puts their radiance into the image - each pixel becomes the inverse-variance weighted mean of its render samples and its prepass samples, one weight for the frame estimated from the image (EXR envgrid:prepassSamples) - in the frame whose prepass ran; a frame whose grid came from the grid cache or an earlier frame of its range has none to count. discarded renders from the render's samples alone.
        lc_sample_size:
          type: number
          minimum: 0.0001
          maximum: 1
          default: 0.02
          description: Light-cache cell size as a fraction of the image width at the point's distance (V-Ray's screen-scale sample size).
        learn_contribution:
          type: string
          enum: [radiance, cosine, bsdf]
          default: bsdf
        learn_classic_fraction:
          type: number
          minimum: 0
          maximum: 1
          default: 0.5
        learn_mix:
          type: number
          minimum: 0
          maximum: 1
          default: 0.2
        env_rotation:
          type: number
          minimum: -1000000
          maximum: 1000000
          default: 0
          description: Environment rotation in degrees.
        env_intensity:
          type: number
          minimum: 0
          maximum: 1.0e+30
          default: 1
        bucket:
          type: integer
          minimum: 8
          maximum: 4096
          default: 64
          description: Render tile (bucket) edge in pixels.
        priority:
          type: integer
          minimum: -100
          maximum: 100
          default: 0
        frames:
          type: string
          pattern: "^[0-9]+(-[0-9]+(x[1-9][0-9]*)?)?$"
          maxLength: 256
          description: |
            A frame range, "N", "A-B" or "A-BxSTEP" (0 <= A <= B <= 10000000, at most 100000 frames): the
            job renders each frame of the scene's animation at time frame / fps, one EXR per frame
            (GET /v1/jobs/{id}/frames/{n}/image.exr). A frame is learned once: frames whose learning inputs
            are equal (nothing moved between them: the same pose of every animated node) share one learning
            (grids_reused), and the grid cache answers frames learned by an earlier job. Not with `frame` or
            `time`.
        frame:
          type: integer
          minimum: 0
          maximum: 10000000
          description: A still of the animation at frame / fps. Absent (and no `time`) - the nodes' own transforms.
        time:
          type: number
          minimum: -1000000000
          maximum: 1000000000
          description: A still of the animation at this time in seconds. Not with `frame`.
        fps:
          type: number
          minimum: 0.001
          maximum: 10000
          default: 24
          description: Frames per second of `frame` and `frames`.

    JobState:
      type: string
      enum: [queued, learning, rendering, assembling, completed, failed, canceled]

    JobError:
      type: object
      required: [task, worker, message]
      properties:
        task:
          type: string
        worker:
          type: string
        message:
          type: string

    JobGrid:
      type: object
      required: [digest, cache_hit]
      properties:
        digest:
          $ref: "#/components/schemas/NullableDigest"
        cache_hit:
          type: boolean

    JobFrame:
      type: object
      description: One frame of the job (a still job has one, numbered 0).
      required: [frame, state, tiles_done, tiles_total, render_seconds, grid, learn_seconds, image_digest, finished_at]
      properties:
        frame:
          type: integer
          minimum: 0
        state:
          type: string
          enum: [active, assembling, completed, failed, canceled]
          description: active (learning or rendering) -> assembling -> completed; failed when one of its tasks (or one of the frame it takes its grid from) failed on 3 workers - the job's other frames go on.
        tiles_done:
          type: integer
          minimum: 0
        tiles_total:
          type: integer
          minimum: 0
        pixels_total:
          type: integer
          minimum: 0
        pixels_converged:
          type: integer
          minimum: 0
          description: Pixels of the frame's finished tiles. Every pixel's sample count is set from its neighbours' pilots (docs/noise_threshold.md), so a pixel has converged, taken every sample it will, once its tile is in.
        estimate_series:
          type: array
          description: The frame's estimate as its tiles came in (at most 48 points, evenly by tile, and the last), for a plot beside the preview. Each tile's error is estimated on the tile alone (its own neighbours and mean luminance); the assembled EXR's estimated_rel_mse, computed across tiles, is the final value; with prepass_samples = counted it is lower than the series' last point, because the assembly adds the prepass's samples, which no tile has. Empty when a finished tile has no recorded error.
          items:
            type: object
            required: [seconds, pixels_converged, estimated_rel_mse]
            properties:
              seconds:
                type: number
                minimum: 0
                description: Since the job started.
              pixels_converged:
                type: integer
                minimum: 0
              estimated_rel_mse:
                type: number
                minimum: 0
                description: Of the frame as it stands, a pixel not rendered yet counting 1 (the relative error of the black it shows), so it falls from 1 to the frame's estimate.
        grid:
          type: object
          required: [digest, cache_hit, learned_by_frame]
          properties:
            digest:
              $ref: "#/components/schemas/NullableDigest"
            cache_hit:
              type: boolean
            learned_by_frame:
              type: integer
              nullable: true
              description: The frame of this job that learns this frame's grid (itself, or an earlier frame with equal learning inputs); null for a cache hit or without a prepass.
        learn_seconds:
          type: number
          nullable: true
          description: Compute time of the learning this frame ran (null when it reused a grid).
        render_seconds:
          type: number
          minimum: 0
          description: Compute time of the frame's finished tiles, summed over workers.
        finished_at:
          type: string
          format: date-time
          nullable: true
        finished_seconds:
          type: number
          nullable: true
          description: finished_at as Unix seconds (sub-second), for per-frame wall times.
        image_digest:
          $ref: "#/components/schemas/NullableDigest"
        estimated_rel_mse:
          type: number
          nullable: true
          minimum: 0
          description: The assembled EXR's estimatedRelMSE (the mean of its noise.error channel, docs/noise_threshold.md); null until the frame is assembled, or when a pixel had one sample and its error is unknown.
        error:
          type: string

    Job:
      type: object
      required:
        - id
        - state
        - created_at
        - started_at
        - finished_at
        - tiles_total
        - tiles_done
        - learn_parts_total
        - learn_parts_done
        - learn_progress
        - samples_per_second
        - eta_seconds
        - learn_seconds
        - grid
        - workers
        - errors
        - image_digest
        - request
      properties:
        id:
          type: string
        state:
          $ref: "#/components/schemas/JobState"
        created_at:
          type: string
          format: date-time
        started_at:
          type: string
          format: date-time
          nullable: true
        finished_at:
          type: string
          format: date-time
          nullable: true
        tiles_total:
          type: integer
          minimum: 0
        paused:
          type: boolean
          description: POST /v1/jobs/{id}/pause - no new task is leased until resume.
        tiles_running:
          type: integer
          minimum: 0
          description: Tiles leased to a worker now.
        tiles_failed:
          type: integer
          minimum: 0
          description: Tiles that failed on 3 workers (POST /v1/jobs/{id}/requeue-failed queues them again).
        tiles_done:
          type: integer
          minimum: 0
        pixels_total:
          type: integer
          minimum: 0
        pixels_converged:
          type: integer
          minimum: 0
          description: Pixels of finished tiles, over all frames (progress in converged pixels, as the frames' pixels_converged).
        learn_parts_total:
          type: integer
          minimum: 0
          description: learn_part tasks of this job (0 when the grid came from the cache, or when the job has the classic sampler and gi = brute and so no prepass); it shrinks when learning stops early and the later rounds' parts are dropped.
        learn_parts_done:
          type: integer
          minimum: 0
        learn_progress:
          type: number
          minimum: 0
          maximum: 1
          nullable: true
          description: Finished parts plus the progress running parts last reported, over learn_parts_total; null without learning.
        samples_per_second:
          type: number
          minimum: 0
        eta_seconds:
          type: number
          minimum: 0
          nullable: true
        learn_seconds:
          type: number
          minimum: 0
          nullable: true
        grid:
          $ref: "#/components/schemas/JobGrid"
        workers:
          type: array
          items:
            type: string
        errors:
          type: array
          items:
            $ref: "#/components/schemas/JobError"
        image_digest:
          $ref: "#/components/schemas/NullableDigest"
          description: The image of a still job (null for a range job - see frames[].image_digest).
        request:
          $ref: "#/components/schemas/JobRequest"
        frames:
          type: array
          items:
            $ref: "#/components/schemas/JobFrame"
        estimated_rel_mse:
          type: number
          nullable: true
          minimum: 0
          description: The mean of the assembled frames' estimated_rel_mse (a still's own); null before the first frame is assembled.
        frames_total:
          type: integer
          minimum: 1
        frames_done:
          type: integer
          minimum: 0
        frames_failed:
          type: integer
          minimum: 0
        grids_learned:
          type: integer
          minimum: 0
          description: Frames that run a learning of their own.
        grids_reused:
          type: integer
          minimum: 0
          description: Frames that use the grid of an earlier frame of this job (equal learning inputs).
        grid_cache_hits:
          type: integer
          minimum: 0
          description: Frames whose grid came from the grid cache (learned by an earlier job).

    JobList:
      type: object
      required: [jobs]
      properties:
        jobs:
          type: array
          items:
            $ref: "#/components/schemas/Job"

    RegisterRequest:
      type: object
      additionalProperties: false
      required: [name]
      properties:
        name:
          type: string
          minLength: 1
          maxLength: 128
        threads:
          type: integer
          minimum: 1
          maximum: 1024
          default: 1
        version:
          type: string
          maxLength: 64
          description: The worker's envgrid version (shown by GET /v1/workers).

    Worker:
      type: object
      required: [id, name, threads, registered_at, last_seen_at, seconds_since_seen, draining, version, current_task,
        tasks_done, tasks_failed]
      properties:
        id:
          type: string
        name:
          type: string
        threads:
          type: integer
        registered_at:
          type: string
          format: date-time
        last_seen_at:
          type: string
          format: date-time
        seconds_since_seen:
          type: number
        draining:
          type: boolean
        version:
          type: string
          nullable: true
        current_task:
          type: string
          nullable: true
        tasks_done:
          type: integer
        tasks_failed:
          type: integer
          description: Failures this worker reported, over all jobs kept.

    RegisterResponse:
      type: object
      required: [worker_id]
      properties:
        worker_id:
          type: string

    LeaseRequest:
      type: object
      additionalProperties: false
      description: Empty object.
      properties: {}

    Rect:
      type: object
      description: Half-open pixel rectangle [x0, x1) x [y0, y1) in frame pixels.
      required: [x0, y0, x1, y1]
      properties:
        x0:
          type: integer
          minimum: 0
        y0:
          type: integer
          minimum: 0
        x1:
          type: integer
          minimum: 1
        y1:
          type: integer
          minimum: 1

    Task:
      type: object
      description: |
        A leased task. The prepass of an adaptive or light-cache job (learning, and with gi = lightcache
        the light cache from the same paths) is split into `learn_part` tasks (the server's
        `--learn-parts`, 8 by default), which any workers run at once, each tracing the learning paths
        `paths` [begin, end) and returning their integer sums; then one `learn` task adds the parts named
        in `parts` (digests, in path order) and returns the light-grid blob; tile tasks wait for it. The
        sums are exact integers, so the blob is the same bits for any split. Parts lie inside learning
        rounds (8 per frame); with gi = brute the server releases a round's parts only when the rounds
        before it are in and the stopping rule asks for more, and drops the rest unleased when it does not
        (learn_parts_total then shrinks). `rect` is present for `tile`
        tasks only. `grid_digest` is the learned light-grid blob to use for tile tasks of adaptive jobs,
        otherwise null. Every task is of one frame (`frame`): a range job has these tasks per frame, except
        that a frame reusing an earlier frame's grid has no learning tasks.
      required: [task_id, lease_id, lease_seconds, kind, job_id, job]
      properties:
        task_id:
          type: string
        lease_id:
          type: string
        lease_seconds:
          type: integer
          minimum: 1
          description: Lease length (60 by default); renewed by each heartbeat.
        kind:
          type: string
          enum: [learn_part, learn, tile]
        job_id:
          type: string
        frame:
          type: integer
          minimum: 0
          description: The frame the task belongs to (render the job's request with frame = this, when the request has `frames`); 0 for a still job.
        job:
          $ref: "#/components/schemas/JobRequest"
        rect:
          $ref: "#/components/schemas/Rect"
        paths:
          type: object
          description: learn_part tasks only; the learning paths [begin, end) of the frame's learn_paths.
          required: [begin, end]
          properties:
            begin:
              type: integer
              format: int64
              minimum: 0
            end:
              type: integer
              format: int64
              minimum: 1
        parts:
          type: array
          description: learn tasks only; the digests of the finished learn_part results, in path order.
          items:
            $ref: "#/components/schemas/Digest"
        grid_digest:
          $ref: "#/components/schemas/NullableDigest"

    HeartbeatRequest:
      type: object
      additionalProperties: false
      required: [worker_id, lease_id]
      properties:
        worker_id:
          type: string
          minLength: 1
        lease_id:
          type: string
          minLength: 1
        progress:
          type: number
          minimum: 0
          maximum: 1
          default: 0

    HeartbeatResponse:
      type: object
      required: [continue]
      properties:
        continue:
          type: boolean
          enum: [true]

    CompleteRequest:
      type: object
      additionalProperties: false
      required: [worker_id, lease_id, result]
      properties:
        worker_id:
          type: string
          minLength: 1
        lease_id:
          type: string
          minLength: 1
        result:
          $ref: "#/components/schemas/Digest"
        seconds:
          type: number
          minimum: 0
          maximum: 1000000000
          default: 0
          description: Wall time spent on the task.
        samples:
          type: integer
          format: int64
          minimum: 0
          maximum: 1000000000000000000
          default: 0
          description: Samples (tile) or learning paths (learn_part) computed; 0 for the learn merge.

    FailRequest:
      type: object
      additionalProperties: false
      required: [worker_id, lease_id, message]
      properties:
        worker_id:
          type: string
          minLength: 1
        lease_id:
          type: string
          minLength: 1
        message:
          type: string
