//! `WorkerPool`: the registered workers, their job slots and their liveness.
//!
//! Workers push nothing: they register and heartbeat, and the coordinator calls them. A
//! worker is leased one slot per job (never more than its `max_jobs`); a lost worker (a failed
//! call, a missed heartbeat) is dropped and comes back by registering again.
//!
//! Runs share the slots fairly: a free slot goes to the run with queued jobs that holds the
//! fewest slots, and among equals to the one that has waited longest. A small run submitted
//! behind a large one gets every other free slot, not the gaps between the large run's
//! iterations.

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

/// A run's claim on slots.
struct Share {
    /// Jobs queued for a slot.
    waiting: usize,
    /// Slots leased now.
    held: usize,
    /// When `waiting` last rose from zero (a pool-wide counter), for first-come order.
    since: u64,
}

/// The registered workers.
pub struct WorkerPool {
    // Std mutexes: they guard small maps and are never held across an await. Where both are
    // taken, `shares` is taken first.
    shares: Mutex<Shares>,
    workers: Mutex<HashMap<String, Entry>>,
    // Jobs done and failed per worker id, kept across re-registrations (a std mutex, as above).
    tallies: Mutex<HashMap<String, Tally>>,
    next_generation: Mutex<u64>,
    changed: watch::Sender<u64>,
    options: ClientOptions,
    metrics: Arc<Metrics>,
}

#[derive(Default)]
struct Shares {
    runs: HashMap<String, Share>,
    clock: u64,
}

/// A run's place in the queue for slots, from [`WorkerPool::demand`]; dropping it withdraws
/// the run.
pub struct Demand {
    pool: Arc<WorkerPool>,
    run_id: String,
}

impl Demand {
    /// Says how many of the run's jobs wait for a slot.
    pub fn set_waiting(&self, waiting: usize) {
        let mut shares = self.pool.shares();
        let clock = shares.clock;
        if let Some(share) = shares.runs.get_mut(&self.run_id) {
            if share.waiting == 0 && waiting > 0 {
                share.since = clock;
            }
            share.waiting = waiting;
        }
        shares.clock += 1;
    }

    /// A free slot for one of the run's jobs, on the least loaded accepting worker, if there
    /// is one and it is this run's turn.
    pub fn try_acquire(&self) -> Option<Lease> {
        let lease = {
            let mut shares = self.pool.shares();
            let mine = shares.runs.get(&self.run_id)?;
            let key = |s: &Share| (s.held, s.since);
            let (my_key, my_id) = (key(mine), self.run_id.as_str());
            let ahead = shares
                .runs
                .iter()
                .filter(|(id, s)| s.waiting > 0 && id.as_str() != my_id)
                .any(|(id, s)| (key(s), id.as_str()) < (my_key, my_id));
            if ahead {
                return None;
            }
            let lease = self.pool.lease_worker(&self.run_id)?;
            let share = shares.runs.get_mut(&self.run_id).expect("checked above");
            share.held += 1;
            share.waiting = share.waiting.saturating_sub(1);
            lease
        };
        // Holding one more slot may have passed the turn to another run.
        self.pool.bump();
        Some(lease)
    }
}

impl Drop for Demand {
    fn drop(&mut self) {
        self.pool.shares().runs.remove(&self.run_id);
        self.pool.bump();
    }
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
    /// The run the slot is leased to.
    run_id: String,
    generation: u64,
    /// A client to the worker.
    pub client: WorkerClient<AuthChannel>,
}

impl Drop for Lease {
    fn drop(&mut self) {
        if let Some(share) = self.pool.shares().runs.get_mut(&self.run_id) {
            share.held = share.held.saturating_sub(1);
        }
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
            shares: Mutex::new(Shares::default()),
            workers: Mutex::new(HashMap::new()),
            tallies: Mutex::new(HashMap::new()),
            next_generation: Mutex::new(0),
            changed,
            options,
            metrics,
        })
    }

    fn shares(&self) -> MutexGuard<'_, Shares> {
        self.shares.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Enters `run_id` in the queue for slots, with no job waiting yet. One per run at a time.
    pub fn demand(self: &Arc<Self>, run_id: &str) -> Demand {
        let mut shares = self.shares();
        let since = shares.clock;
        shares.runs.insert(run_id.to_string(), Share { waiting: 0, held: 0, since });
        Demand { pool: self.clone(), run_id: run_id.to_string() }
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

    /// A free slot on the least loaded accepting worker, if any, leased to `run_id`.
    fn lease_worker(self: &Arc<Self>, run_id: &str) -> Option<Lease> {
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
            run_id: run_id.to_string(),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A pool with one worker of `slots` slots. Its URL is never dialled: the client connects
    /// lazily, and these tests only lease.
    fn pool(slots: usize) -> Arc<WorkerPool> {
        let pool = WorkerPool::new(ClientOptions::default(), Arc::new(Metrics::new()));
        pool.register("w", "http://127.0.0.1:9", slots).expect("a valid URL");
        pool
    }

    #[tokio::test]
    async fn a_freed_slot_goes_to_the_run_holding_fewer() {
        let pool = pool(2);
        let large = pool.demand("large");
        large.set_waiting(8);
        let a = large.try_acquire().expect("a free slot");
        let b = large.try_acquire().expect("a second free slot");
        assert!(large.try_acquire().is_none(), "the worker has two slots");

        // A small run queues behind the large one, which holds both slots.
        let small = pool.demand("small");
        small.set_waiting(1);
        drop(a);
        assert!(large.try_acquire().is_none(), "the large run holds more: not its turn");
        let s = small.try_acquire().expect("the small run's turn");
        assert!(small.try_acquire().is_none());

        // Both hold one; the small run has nothing queued, so the next slot is the large run's.
        drop(b);
        let c = large.try_acquire().expect("the large run's turn");
        drop((s, c));
    }

    #[tokio::test]
    async fn among_equals_the_run_that_waited_longest_goes_first() {
        let pool = pool(1);
        let holder = pool.demand("holder");
        holder.set_waiting(1);
        let lease = holder.try_acquire().expect("a free slot");
        let first = pool.demand("first");
        let second = pool.demand("second");
        // "second" queues its job first, though it entered the pool later.
        second.set_waiting(1);
        first.set_waiting(1);
        holder.set_waiting(1);
        drop(lease);
        assert!(first.try_acquire().is_none(), "second has waited longer");
        assert!(holder.try_acquire().is_none(), "holder waited least");
        let l = second.try_acquire().expect("second's turn");
        drop(l);
        assert!(holder.try_acquire().is_none(), "first has waited longer than holder");
        let l = first.try_acquire().expect("first's turn");
        drop(l);
        assert!(holder.try_acquire().is_some());
    }

    #[tokio::test]
    async fn a_withdrawn_run_does_not_keep_its_turn() {
        let pool = pool(1);
        let gone = pool.demand("gone");
        gone.set_waiting(3);
        let other = pool.demand("other");
        other.set_waiting(1);
        assert!(other.try_acquire().is_none(), "gone entered first");
        drop(gone);
        assert!(other.try_acquire().is_some(), "the slot is not held for a run that left");
    }
}
