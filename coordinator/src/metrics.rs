//! The coordinator's Prometheus metrics, under the names of the CLI contract.

use std::sync::atomic::AtomicU64;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

/// The `run` label of per-run gauges.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RunLabel {
    /// The run's id.
    pub run: String,
}

/// A gauge holding an f64.
pub type FloatGauge = Gauge<f64, AtomicU64>;

/// Every coordinator metric.
pub struct Metrics {
    registry: Registry,
    /// `cgps_jobs_dispatched_total`: job attempts sent to workers.
    pub jobs_dispatched: Counter,
    /// `cgps_jobs_retried_total`: attempts re-dispatched after a worker was lost, timed out or
    /// refused the job.
    pub jobs_retried: Counter,
    /// `cgps_jobs_failed_total`: jobs that failed the run (application errors, or out of
    /// attempts).
    pub jobs_failed: Counter,
    /// `cgps_job_results_dropped_total`: late duplicate or misrouted results ignored.
    pub results_dropped: Counter,
    /// `cgps_workers_alive`: registered workers.
    pub workers_alive: Gauge,
    /// `cgps_job_duration_seconds`: dispatch to result, per successful attempt.
    pub job_duration: Histogram,
    /// `cgps_policy_fit_seconds`: the policy fit of each iteration.
    pub policy_fit: Histogram,
    /// `cgps_iteration{run}`: completed iterations.
    pub iteration: Family<RunLabel, Gauge>,
    /// `cgps_run_cost_q{run}`: mean over conditions of q_i's cost.
    pub cost_q: Family<RunLabel, FloatGauge>,
    /// `cgps_run_cost_policy{run}`: mean over training conditions of the policy's cost.
    pub cost_policy: Family<RunLabel, FloatGauge>,
    /// `cgps_run_kl{run}`: mean KL between policy and q over conditions.
    pub kl: Family<RunLabel, FloatGauge>,
    /// `cgps_run_lambda_mean{run}`: mean λ_t.
    pub lambda_mean: Family<RunLabel, FloatGauge>,
    /// `cgps_run_effective_sample_size_min{run}`: the smallest effective sample size of the
    /// importance weights over conditions and time steps (ISGPS runs only).
    pub ess_min: Family<RunLabel, FloatGauge>,
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

impl Metrics {
    /// Fresh metrics.
    pub fn new() -> Self {
        let mut r = Registry::default();
        let m = Self {
            jobs_dispatched: Counter::default(),
            jobs_retried: Counter::default(),
            jobs_failed: Counter::default(),
            results_dropped: Counter::default(),
            workers_alive: Gauge::default(),
            // 1 ms to ~9 min.
            job_duration: Histogram::new(exponential_buckets(0.001, 2.0, 20)),
            policy_fit: Histogram::new(exponential_buckets(0.001, 2.0, 20)),
            iteration: Family::default(),
            cost_q: Family::default(),
            cost_policy: Family::default(),
            kl: Family::default(),
            lambda_mean: Family::default(),
            ess_min: Family::default(),
            registry: Registry::default(),
        };
        r.register(
            "cgps_jobs_dispatched",
            "Job attempts sent to workers",
            m.jobs_dispatched.clone(),
        );
        r.register(
            "cgps_jobs_retried",
            "Job attempts re-dispatched after a lost, slow or refusing worker",
            m.jobs_retried.clone(),
        );
        r.register("cgps_jobs_failed", "Jobs that failed their run", m.jobs_failed.clone());
        r.register(
            "cgps_job_results_dropped",
            "Late duplicate or misrouted job results ignored",
            m.results_dropped.clone(),
        );
        r.register(
            "cgps_workers_alive",
            "Registered, heartbeating workers",
            m.workers_alive.clone(),
        );
        r.register(
            "cgps_job_duration_seconds",
            "Dispatch-to-result time of successful job attempts",
            m.job_duration.clone(),
        );
        r.register(
            "cgps_policy_fit_seconds",
            "Policy fit time per iteration",
            m.policy_fit.clone(),
        );
        r.register("cgps_iteration", "Completed iterations of a run", m.iteration.clone());
        r.register(
            "cgps_run_cost_q",
            "Mean cost of the trajectory distributions q_i",
            m.cost_q.clone(),
        );
        r.register(
            "cgps_run_cost_policy",
            "Mean cost of the deterministic policy on the training conditions",
            m.cost_policy.clone(),
        );
        r.register("cgps_run_kl", "Mean KL divergence between policy and q_i", m.kl.clone());
        r.register("cgps_run_lambda_mean", "Mean dual variable lambda_t", m.lambda_mean.clone());
        r.register(
            "cgps_run_effective_sample_size_min",
            "Smallest effective sample size of the importance weights (ISGPS)",
            m.ess_min.clone(),
        );
        Self { registry: r, ..m }
    }

    /// The metrics in the Prometheus text format.
    pub fn render(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail.
        let _ = encode(&mut out, &self.registry);
        out
    }
}
