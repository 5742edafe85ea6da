//! `WorkerPool`: the registered workers, their job slots and their liveness.
//!
//! Workers push nothing: they register and heartbeat, and the coordinator calls them. A
//! worker is leased one slot per job (never more than its `max_jobs`); a lost worker (a failed
//! call, a missed heartbeat) is dropped and comes back by registering again.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use cgps_proto::client::{self, AuthChannel, ClientOptions};
use cgps_proto::pb::worker_client::WorkerClient;
use serde::Serialize;
use tokio::sync::watch;

use crate::metrics::Metrics;

struct Entry {
    url: String,
    client: WorkerClient<AuthChannel>,
    max_jobs: usize,
    running: usize,
    accepting: bool,
    /// The worker refused a job for want of a slot: it is running jobs this coordinator did not
    /// lease (a previous coordinator's, before a restart). No job goes to it until a heartbeat
    /// reports a free slot, so a re-dispatch does not spin through its attempts.
    full: bool,
    last_seen: Instant,
    generation: u64,
}

/// The registered workers.
pub struct WorkerPool {
    // A std mutex: it guards a small map and is never held across an await.
    workers: Mutex<HashMap<String, Entry>>,
    // Jobs done and failed per worker id, kept across re-registrations (a std mutex, as above).
    tallies: Mutex<HashMap<String, Tally>>,
    next_generation: Mutex<u64>,
    changed: watch::Sender<u64>,
    options: ClientOptions,
    metrics: Arc<Metrics>,
}

/// Job attempts a worker has answered, as the scheduler counted them.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Tally {
    /// Attempts that returned a result.
    pub done: u64,
    /// Attempts that failed (an error, a deadline, the worker lost mid-job).
    pub failed: u64,
}

/// A registered worker, as the dashboard shows it.
#[derive(Debug, Clone, Serialize)]
pub struct WorkerView {
    /// The worker's id.
    pub id: String,
    /// The URL jobs are sent to.
    pub url: String,
    /// Job slots.
    pub slots: usize,
    /// Jobs this coordinator has running there.
    pub running: usize,
    /// Whether it takes new jobs (false while it drains).
    pub accepting: bool,
    /// Seconds since its last heartbeat (or registration).
    pub last_heartbeat_seconds: f64,
    /// Its attempts so far.
    #[serde(flatten)]
    pub tally: Tally,
}

/// One job slot on one worker; dropping it frees the slot.
pub struct Lease {
    pool: Arc<WorkerPool>,
    /// The worker's id.
    pub worker_id: String,
    generation: u64,
    /// A client to the worker.
    pub client: WorkerClient<AuthChannel>,
}

impl Drop for Lease {
    fn drop(&mut self) {
        self.pool.release(&self.worker_id, self.generation);
    }
}

impl Lease {
    /// Resolves once the pool no longer holds this lease's worker (it missed its heartbeats,
    /// or another call to it failed at the transport level), even if it registered again
    /// since: a job in flight there is then given to another worker rather than waited for.
    pub async fn lost(&self) {
        let mut changed = self.pool.subscribe();
        loop {
            let held = self
                .pool
                .lock()
                .get(&self.worker_id)
                .is_some_and(|e| e.generation == self.generation);
            if !held {
                return;
            }
            if changed.changed().await.is_err() {
                std::future::pending::<()>().await;
            }
        }
    }

    /// Drops the worker from the pool (its call failed at the transport level); it is back
    /// once it registers again.
    pub fn mark_lost(&self) {
        self.pool.remove(&self.worker_id, self.generation);
    }

    /// The worker said all its slots are taken (`RESOURCE_EXHAUSTED`) although this lease
    /// counted one as free: it is busy with jobs the pool does not know of. Sends it nothing
    /// until a heartbeat reports fewer running jobs than slots.
    pub fn mark_full(&self) {
        if let Some(e) = self.pool.lock().get_mut(&self.worker_id)
            && e.generation == self.generation
        {
            e.full = true;
        }
        self.pool.bump();
    }

    /// Stops sending this worker new jobs until its next heartbeat says otherwise.
    pub fn mark_not_accepting(&self) {
        if let Some(e) = self.pool.lock().get_mut(&self.worker_id)
            && e.generation == self.generation
        {
            e.accepting = false;
        }
        self.pool.bump();
    }
}

impl WorkerPool {
    /// An empty pool whose clients connect with `options`.
    pub fn new(options: ClientOptions, metrics: Arc<Metrics>) -> Arc<Self> {
        let (changed, _) = watch::channel(0);
        Arc::new(Self {
            workers: Mutex::new(HashMap::new()),
            tallies: Mutex::new(HashMap::new()),
            next_generation: Mutex::new(0),
            changed,
            options,
            metrics,
        })
    }

    fn lock(&self) -> MutexGuard<'_, HashMap<String, Entry>> {
        // A poisoned map only means a panic elsewhere while it was held; its data is still a
        // consistent map.
        self.workers.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn bump(&self) {
        self.changed.send_modify(|v| *v = v.wrapping_add(1));
        self.metrics.workers_alive.set(self.lock().len() as i64);
    }

    /// A receiver that changes whenever a slot may have become free.
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// Checks that `url` answers as a worker before it is sent jobs: its health service, over
    /// the connection the jobs would use (TLS, token), reports `cgps.v1.Worker` SERVING within
    /// `timeout`. Without a token anyone can register; this keeps an address that is not a
    /// worker (a typo, the coordinator's own, a hostile one) out of the pool.
    pub async fn probe(&self, url: &str, timeout: Duration) -> Result<(), String> {
        use tonic_health::pb::health_check_response::ServingStatus;
        use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
        let channel = client::lazy_channel(url, &self.options)?;
        let request = HealthCheckRequest { service: "cgps.v1.Worker".into() };
        let mut health = HealthClient::new(channel);
        match tokio::time::timeout(timeout, health.check(request)).await {
            Err(_) => Err(format!("{url} did not answer a health check within {timeout:?}")),
            Ok(Err(status)) => Err(format!(
                "{url} does not serve cgps.v1.Worker: {:?} {}",
                status.code(),
                status.message()
            )),
            Ok(Ok(r)) if r.get_ref().status == ServingStatus::Serving as i32 => Ok(()),
            Ok(Ok(r)) => Err(format!(
                "{url} reports cgps.v1.Worker {:?}",
                ServingStatus::try_from(r.get_ref().status).unwrap_or(ServingStatus::Unknown)
            )),
        }
    }

    /// Adds (or replaces) a worker with `max_jobs` slots, reachable at `url`. Fails on an
    /// unusable URL.
    pub fn register(&self, worker_id: &str, url: &str, max_jobs: usize) -> Result<(), String> {
        let client = client::worker(client::lazy_channel(url, &self.options)?);
        let generation = {
            let mut g = self.next_generation.lock().unwrap_or_else(|p| p.into_inner());
            *g += 1;
            *g
        };
        let entry = Entry {
            url: url.to_string(),
            client,
            max_jobs: max_jobs.max(1),
            running: 0,
            accepting: true,
            full: false,
            last_seen: Instant::now(),
            generation,
        };
        self.lock().insert(worker_id.to_string(), entry);
        tracing::info!(worker = worker_id, url, max_jobs, "worker registered");
        self.bump();
        Ok(())
    }

    /// Records a heartbeat with the worker's own count of running jobs; `false` when the
    /// worker is unknown (it must register again).
    pub fn heartbeat(&self, worker_id: &str, accepting: bool, running_jobs: usize) -> bool {
        let known = match self.lock().get_mut(worker_id) {
            Some(e) => {
                e.last_seen = Instant::now();
                e.accepting = accepting;
                if running_jobs < e.max_jobs {
                    e.full = false;
                }
                true
            }
            None => false,
        };
        if known {
            self.bump();
        }
        known
    }

    /// Drops workers that have not heartbeated within `timeout`; returns their ids.
    pub fn reap(&self, timeout: Duration) -> Vec<String> {
        let now = Instant::now();
        let gone: Vec<String> = {
            let mut w = self.lock();
            let gone: Vec<String> = w
                .iter()
                .filter(|(_, e)| now.duration_since(e.last_seen) > timeout)
                .map(|(id, _)| id.clone())
                .collect();
            for id in &gone {
                w.remove(id);
            }
            gone
        };
        if !gone.is_empty() {
            tracing::warn!(workers = ?gone, "workers missed their heartbeats; dropped");
            self.bump();
        }
        gone
    }

    /// Counts an attempt `worker_id` answered, a result (`done`) or a failure.
    pub fn tally(&self, worker_id: &str, done: bool) {
        let mut t = self.tallies.lock().unwrap_or_else(|p| p.into_inner());
        let t = t.entry(worker_id.to_string()).or_default();
        if done {
            t.done += 1;
        } else {
            t.failed += 1;
        }
    }

    /// Every registered worker, by id.
    pub fn views(&self) -> Vec<WorkerView> {
        let tallies = self.tallies.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let now = Instant::now();
        let mut v: Vec<WorkerView> = self
            .lock()
            .iter()
            .map(|(id, e)| WorkerView {
                id: id.clone(),
                url: e.url.clone(),
                slots: e.max_jobs,
                running: e.running,
                accepting: e.accepting && !e.full,
                last_heartbeat_seconds: now.duration_since(e.last_seen).as_secs_f64(),
                tally: tallies.get(id).copied().unwrap_or_default(),
            })
            .collect();
        v.sort_by(|a, b| a.id.cmp(&b.id));
        v
    }

    /// Registered workers.
    pub fn alive(&self) -> usize {
        self.lock().len()
    }

    /// The URLs of the registered workers, by id.
    pub fn urls(&self) -> Vec<(String, String)> {
        let mut v: Vec<_> = self.lock().iter().map(|(id, e)| (id.clone(), e.url.clone())).collect();
        v.sort();
        v
    }

    /// A free slot on the least loaded accepting worker, if any.
    pub fn try_acquire(self: &Arc<Self>) -> Option<Lease> {
        let mut w = self.lock();
        let (id, e) = w
            .iter_mut()
            .filter(|(_, e)| e.accepting && !e.full && e.running < e.max_jobs)
            // Fewest running jobs relative to capacity first; ids break ties so that the
            // choice does not depend on hash order.
            .min_by(|(ia, a), (ib, b)| {
                (a.running * b.max_jobs).cmp(&(b.running * a.max_jobs)).then_with(|| ia.cmp(ib))
            })?;
        e.running += 1;
        Some(Lease {
            pool: self.clone(),
            worker_id: id.clone(),
            generation: e.generation,
            client: e.client.clone(),
        })
    }

    fn release(&self, worker_id: &str, generation: u64) {
        if let Some(e) = self.lock().get_mut(worker_id)
            && e.generation == generation
        {
            e.running = e.running.saturating_sub(1);
        }
        self.bump();
    }

    fn remove(&self, worker_id: &str, generation: u64) {
        let removed = {
            let mut w = self.lock();
            match w.get(worker_id) {
                Some(e) if e.generation == generation => w.remove(worker_id).is_some(),
                _ => false,
            }
        };
        if removed {
            tracing::warn!(worker = worker_id, "worker lost; dropped until it registers again");
            self.bump();
        }
    }
}
