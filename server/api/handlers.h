// One handler per operation of proto/openapi.yaml, named after its operationId (createJob: create_job),
// in one file per tag: health.cpp, dashboard.cpp, assets.cpp, jobs.cpp, workers.cpp. The routes that
// reach them: server/http_api.cpp, add_routes().
#pragma once
#include "server/api/api_context.h"

namespace envgrid::api {

// health: probes, metrics, the queue for autoscalers, the contract itself.
void healthz(ApiContext& api, const Request& req, Response& res);
void readyz(ApiContext& api, const Request& req, Response& res);
void metrics(ApiContext& api, const Request& req, Response& res);
void queue(ApiContext& api, const Request& req, Response& res);
void auth_check(ApiContext& api, const Request& req, Response& res);
void openapi(ApiContext& api, const Request& req, Response& res);

// dashboard: its files and its live feed.
void dashboard(ApiContext& api, const Request& req, Response& res);
void dashboard_file(ApiContext& api, const Request& req, Response& res);
void events(ApiContext& api, const Request& req, Response& res);

// assets: content-addressed files (HEAD is GET's, by httplib).
void get_asset(ApiContext& api, const Request& req, Response& res);
void put_asset(ApiContext& api, const Request& req, Response& res, const httplib::ContentReader& reader);

// jobs: submit, follow, act on, and fetch the images of jobs.
void create_job(ApiContext& api, const Request& req, Response& res);
void list_jobs(ApiContext& api, const Request& req, Response& res);
void get_job(ApiContext& api, const Request& req, Response& res);
void delete_job(ApiContext& api, const Request& req, Response& res);
void cancel_job(ApiContext& api, const Request& req, Response& res);
void pause_job(ApiContext& api, const Request& req, Response& res);
void resume_job(ApiContext& api, const Request& req, Response& res);
void requeue_failed(ApiContext& api, const Request& req, Response& res);
void job_tasks(ApiContext& api, const Request& req, Response& res);
void get_job_image(ApiContext& api, const Request& req, Response& res);
void get_job_frame_image(ApiContext& api, const Request& req, Response& res);
void get_job_preview(ApiContext& api, const Request& req, Response& res);

// workers: the farm's workers, and the worker protocol (register, lease, report on a task).
void list_workers(ApiContext& api, const Request& req, Response& res);
void remove_worker(ApiContext& api, const Request& req, Response& res);
void drain_worker(ApiContext& api, const Request& req, Response& res);
void register_worker(ApiContext& api, const Request& req, Response& res);
void lease_task(ApiContext& api, const Request& req, Response& res);
void heartbeat_task(ApiContext& api, const Request& req, Response& res);
void complete_task(ApiContext& api, const Request& req, Response& res);
void fail_task(ApiContext& api, const Request& req, Response& res);

}  // namespace envgrid::api
