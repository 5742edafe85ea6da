//! Tracing across processes: with OTEL_EXPORTER_OTLP_ENDPOINT pointing at a test collector,
//! the coordinator exports run → iteration → dispatch spans and the workers export job spans
//! that are children of the dispatch spans (W3C traceparent in the gRPC metadata), so every
//! job of an iteration sits in the trace of that iteration.

use std::collections::HashMap;
use std::time::Duration;

use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker};
use cgps_tests::clients::{self, submit, wait_workers, watch_all};
use cgps_tests::config;
use cgps_tests::otlp::OtlpReceiver;

#[tokio::test(flavor = "multi_thread")]
async fn worker_job_spans_are_children_of_the_coordinators_dispatch_spans() {
    let receiver = OtlpReceiver::start().await;
    let env = vec![
        ("OTEL_EXPORTER_OTLP_ENDPOINT", format!("http://{}", receiver.addr)),
        ("OTEL_BSP_SCHEDULE_DELAY", "100".to_string()),
    ];
    let dir = tempfile::tempdir().expect("temp dir");
    let mut coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &env);
    let mut workers: Vec<Worker> =
        (0..2).map(|_| Worker::start(dir.path(), &coordinator.url, 1, &[], &env)).collect();
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, None);
    submit(&mut c, "traced", &config("swimmer-tiny.toml")).await;
    watch_all(&mut c, "traced", 0, Duration::from_secs(120)).await;

    // SIGTERM flushes the exporters; the workers drain first.
    for w in &mut workers {
        assert_eq!(
            w.proc.terminate(Duration::from_secs(20)),
            Some(0),
            "worker exits cleanly on SIGTERM"
        );
    }
    assert_eq!(
        coordinator.proc.terminate(Duration::from_secs(20)),
        Some(0),
        "coordinator exits cleanly on SIGTERM"
    );

    let spans = receiver.spans();
    let of = |service: &str, name: &str| -> Vec<_> {
        spans.iter().filter(|s| s.service == service && s.name == name).cloned().collect()
    };
    let runs = of("cgps-coordinator", "run");
    let iterations = of("cgps-coordinator", "iteration");
    let dispatches = of("cgps-coordinator", "dispatch");
    let jobs = of("cgps-worker", "job");
    assert_eq!(
        runs.len(),
        1,
        "one run span; got names {:?}",
        spans.iter().map(|s| &s.name).collect::<Vec<_>>()
    );
    assert_eq!(iterations.len(), 2);
    assert_eq!(dispatches.len(), 4, "2 iterations x 2 conditions");
    assert_eq!(jobs.len(), 4, "every job traced on its worker");

    let trace = &runs[0].trace_id;
    assert_eq!(trace.len(), 16);
    let by_id: HashMap<&Vec<u8>, &cgps_tests::otlp::ReceivedSpan> =
        spans.iter().map(|s| (&s.span_id, s)).collect();
    for it in &iterations {
        assert_eq!(&it.trace_id, trace);
        assert_eq!(
            it.parent_span_id, runs[0].span_id,
            "iteration spans are children of the run span"
        );
    }
    for job in &jobs {
        assert_eq!(&job.trace_id, trace, "the worker's job span shares the coordinator's trace");
        let parent = by_id.get(&job.parent_span_id).expect("the job's parent span was exported");
        assert_eq!(
            parent.name, "dispatch",
            "a job span's parent is the coordinator's dispatch span"
        );
        let grandparent =
            by_id.get(&parent.parent_span_id).expect("the dispatch's parent was exported");
        assert_eq!(grandparent.name, "iteration");
        let attr = |s: &cgps_tests::otlp::ReceivedSpan, k: &str| {
            s.attributes.iter().find(|(a, _)| a == k).map(|(_, v)| v.clone()).unwrap_or_default()
        };
        assert_eq!(attr(job, "condition"), attr(parent, "condition"));
        assert_eq!(attr(job, "iteration"), attr(grandparent, "iteration"));
        assert_eq!(attr(job, "run"), "traced");
    }
}
