//! Prometheus text exposition: HTTP requests by route and status, jobs by state, queue, rows and bytes
//! the store holds, solver steps, durations.

use super::state::AppState;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;

/// HTTP request counters keyed by (method, route template, status).
#[derive(Debug, Default)]
pub struct HttpMetrics {
    requests: Mutex<BTreeMap<(String, String, u16), u64>>,
    by_tenant: Mutex<BTreeMap<(String, u16), u64>>,
}

impl HttpMetrics {
    /// Counts one response.
    pub fn record(&self, method: &str, route: &str, status: u16) {
        let mut map = self.requests.lock().unwrap_or_else(|e| e.into_inner());
        *map.entry((method.to_string(), route.to_string(), status)).or_insert(0) += 1;
    }

    /// Counts one response served to an authenticated tenant.
    pub fn record_tenant(&self, tenant: &str, status: u16) {
        let mut map = self.by_tenant.lock().unwrap_or_else(|e| e.into_inner());
        *map.entry((tenant.to_string(), status)).or_insert(0) += 1;
    }

    /// Renders every metric of the service in the Prometheus text format (version 0.0.4).
    pub async fn render(&self, app: &AppState) -> String {
        let queue = app.queue();
        let mut out = String::new();
        let _ = writeln!(out, "# HELP spall_http_requests_total HTTP responses by method, route template and status.");
        let _ = writeln!(out, "# TYPE spall_http_requests_total counter");
        for ((method, route, status), n) in self.requests.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            let _ = writeln!(
                out,
                "spall_http_requests_total{{method=\"{}\",route=\"{}\",status=\"{status}\"}} {n}",
                escape(method),
                escape(route)
            );
        }
        let _ = writeln!(out, "# HELP spall_tenant_requests_total Authenticated HTTP responses by tenant and status.");
        let _ = writeln!(out, "# TYPE spall_tenant_requests_total counter");
        for ((tenant, status), n) in self.by_tenant.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            let _ =
                writeln!(out, "spall_tenant_requests_total{{tenant=\"{}\",status=\"{status}\"}} {n}", escape(tenant));
        }
        // The store's figures are shared by every replica; a failed read leaves them out of this scrape.
        match queue.store().stats().await {
            Ok(stats) => {
                let _ = writeln!(out, "# HELP spall_jobs Jobs held by the store, by status (all replicas).");
                let _ = writeln!(out, "# TYPE spall_jobs gauge");
                for (status, n) in &stats.jobs_by_status {
                    let _ = writeln!(out, "spall_jobs{{status=\"{}\"}} {n}", status.as_str());
                }
                let _ = writeln!(
                    out,
                    "# HELP spall_tenant_jobs Jobs held by the store, by tenant and status (all replicas)."
                );
                let _ = writeln!(out, "# TYPE spall_tenant_jobs gauge");
                for (tenant, status, n) in &stats.jobs_by_tenant {
                    let _ = writeln!(
                        out,
                        "spall_tenant_jobs{{tenant=\"{}\",status=\"{}\"}} {n}",
                        escape(tenant),
                        status.as_str()
                    );
                }
                let queued = stats.jobs_by_status.iter().find(|(s, _)| *s == crate::store::JobStatus::Queued);
                let _ = writeln!(out, "# HELP spall_queue_depth Jobs waiting for a worker (all replicas).");
                let _ = writeln!(out, "# TYPE spall_queue_depth gauge");
                let _ = writeln!(out, "spall_queue_depth {}", queued.map_or(0, |(_, n)| *n));
                let _ = writeln!(out, "# HELP spall_store_bytes Bytes of signal held by the store.");
                let _ = writeln!(out, "# TYPE spall_store_bytes gauge");
                let _ = writeln!(out, "spall_store_bytes {}", stats.signal_bytes);
                let _ = writeln!(out, "# HELP spall_store_rows Rows held by the store, by table.");
                let _ = writeln!(out, "# TYPE spall_store_rows gauge");
                let jobs: u64 = stats.jobs_by_status.iter().map(|(_, n)| n).sum();
                for (table, n) in [
                    ("jobs", jobs),
                    ("chunks", stats.chunk_rows),
                    ("tombstones", stats.tombstones),
                    ("instances", stats.instances),
                ] {
                    let _ = writeln!(out, "spall_store_rows{{table=\"{table}\"}} {n}");
                }
                let _ = writeln!(out, "# HELP spall_store_up 1 when the store answered this scrape.");
                let _ = writeln!(out, "# TYPE spall_store_up gauge");
                let _ = writeln!(out, "spall_store_up 1");
            }
            Err(e) => {
                tracing::warn!(error = %e, "store statistics unavailable for /metrics");
                let _ = writeln!(out, "# TYPE spall_store_up gauge");
                let _ = writeln!(out, "spall_store_up 0");
            }
        }
        let _ = writeln!(out, "# HELP spall_queue_capacity Configured queue capacity.");
        let _ = writeln!(out, "# TYPE spall_queue_capacity gauge");
        let _ = writeln!(out, "spall_queue_capacity {}", queue.capacity());
        let _ = writeln!(out, "# HELP spall_running_jobs Jobs running on this instance.");
        let _ = writeln!(out, "# TYPE spall_running_jobs gauge");
        let _ = writeln!(out, "spall_running_jobs {}", app.runner().running_jobs());
        let snap = app.runner().metrics().snapshot();
        let _ = writeln!(
            out,
            "# HELP spall_solver_steps_total Internal solver steps taken by finished jobs (cancelled ones too)."
        );
        let _ = writeln!(out, "# TYPE spall_solver_steps_total counter");
        let _ = writeln!(out, "spall_solver_steps_total {}", snap.solver_steps);
        let _ = writeln!(out, "# HELP spall_solver_newton_iterations_total Newton iterations spent by finished jobs.");
        let _ = writeln!(out, "# TYPE spall_solver_newton_iterations_total counter");
        let _ = writeln!(out, "spall_solver_newton_iterations_total {}", snap.newton_iterations);
        let _ = writeln!(out, "# HELP spall_jobs_finished_total Jobs that reached a terminal status since start.");
        let _ = writeln!(out, "# TYPE spall_jobs_finished_total counter");
        for (status, n) in &snap.finished_by_status {
            let _ = writeln!(out, "spall_jobs_finished_total{{status=\"{}\"}} {n}", status.as_str());
        }
        let _ = writeln!(out, "# HELP spall_job_duration_seconds Wall time of finished jobs on a worker.");
        let _ = writeln!(out, "# TYPE spall_job_duration_seconds histogram");
        for (bound, n) in &snap.duration_buckets {
            let _ = writeln!(out, "spall_job_duration_seconds_bucket{{le=\"{bound}\"}} {n}");
        }
        let _ = writeln!(out, "spall_job_duration_seconds_bucket{{le=\"+Inf\"}} {}", snap.duration_count);
        let _ = writeln!(out, "spall_job_duration_seconds_sum {}", snap.duration_sum_s);
        let _ = writeln!(out, "spall_job_duration_seconds_count {}", snap.duration_count);
        out
    }
}

fn escape(label: &str) -> String {
    label.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}
