//! The worker's Prometheus metrics.

use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

/// The worker's metrics and the registry that renders them.
pub struct WorkerMetrics {
    registry: Registry,
    /// `cgps_worker_jobs_running`: jobs running now.
    pub jobs_running: Gauge,
    /// `cgps_worker_jobs_completed_total`: jobs finished with a result.
    pub jobs_completed: Counter,
    /// `cgps_worker_jobs_failed_total`: jobs that ended in an error.
    pub jobs_failed: Counter,
    /// `cgps_worker_job_seconds`: compute time per job.
    pub job_seconds: Histogram,
}

impl Default for WorkerMetrics {
    fn default() -> Self {
        Self::new()
    }
}

impl WorkerMetrics {
    /// Fresh metrics, registered under their contract names.
    pub fn new() -> Self {
        let mut registry = Registry::default();
        let jobs_running = Gauge::default();
        let jobs_completed = Counter::default();
        let jobs_failed = Counter::default();
        // 1 ms to ~9 min: tiny test jobs up to long walker jobs.
        let job_seconds = Histogram::new(exponential_buckets(0.001, 2.0, 20));
        registry.register(
            "cgps_worker_jobs_running",
            "Jobs running on this worker now",
            jobs_running.clone(),
        );
        registry.register(
            "cgps_worker_jobs_completed",
            "Jobs this worker finished with a result",
            jobs_completed.clone(),
        );
        registry.register(
            "cgps_worker_jobs_failed",
            "Jobs this worker finished with an error",
            jobs_failed.clone(),
        );
        registry.register(
            "cgps_worker_job_seconds",
            "Compute time per job on this worker",
            job_seconds.clone(),
        );
        Self { registry, jobs_running, jobs_completed, jobs_failed, job_seconds }
    }

    /// The metrics in the Prometheus text format.
    pub fn render(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail.
        let _ = encode(&mut out, &self.registry);
        out
    }
}
