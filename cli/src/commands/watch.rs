//! `cgps watch`: follow a run's events.

use std::process::ExitCode;

use cgps_core::verdict::Verdict;
use cgps_proto::client::AuthChannel;
use cgps_proto::pb::{self, coordinator_client::CoordinatorClient, run_event::Kind};
use tokio_stream::StreamExt;

use crate::connect::{CoordinatorArgs, status_error};
use crate::outcome::{Ended, RequireSuccess, state_word};

/// Stream a run's events (its whole history first) until the run ends, then the final
/// policy's task test on every condition. Exits 0 when the run finished, 1 when it failed or
/// was cancelled, and with --require-success 3 when the policy fails the task test.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run's id.
    pub run_id: String,
    #[command(flatten)]
    pub require: RequireSuccess,
    #[command(flatten)]
    pub coordinator: CoordinatorArgs,
}

/// One line describing an event.
pub fn describe(e: &pb::RunEvent) -> String {
    let mean =
        |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
    match &e.kind {
        Some(Kind::Iteration(r)) => {
            let lambda = r.lambda.unwrap_or_default();
            let t = r.timings.unwrap_or_default();
            format!(
                "iteration {:>3}  cost q {:>12.4}  cost pi {:>12.4}  test {:>12.4}  kl {:>10.4}  lambda {:.3e}  {:.2}s",
                r.iteration + 1,
                mean(&r.cost_q),
                mean(&r.cost_policy),
                mean(&r.cost_policy_test),
                mean(&r.kl),
                lambda.mean,
                t.total
            )
        }
        Some(Kind::State(s)) => {
            let state = pb::RunState::try_from(s.state).unwrap_or(pb::RunState::Unspecified);
            format!("state {}: {}", state_word(state), s.message)
        }
        Some(Kind::Verdict(v)) => match Verdict::try_from(v.clone()) {
            Ok(v) => format!("the final policy's task test, per condition:\n{v}"),
            Err(e) => format!("(a verdict that does not decode: {e})"),
        },
        None => "(empty event)".to_string(),
    }
}

/// Streams the events of `run_id` from `from` to the run's end, calling `on_event` for each;
/// returns the final state and the verdict. Reconnects (continuing from the last sequence) when the stream
/// breaks, e.g. across a coordinator restart.
pub async fn follow(
    client: &mut CoordinatorClient<AuthChannel>,
    run_id: &str,
    mut on_event: impl FnMut(&pb::RunEvent),
) -> anyhow::Result<Ended> {
    let mut next = 0;
    let mut verdict = None;
    let mut failures = 0;
    loop {
        let stream = client
            .watch_run(pb::WatchRunRequest { run_id: run_id.to_string(), from_sequence: next })
            .await;
        match stream {
            Ok(resp) => {
                let mut stream = resp.into_inner();
                while let Some(item) = stream.next().await {
                    match item {
                        Ok(e) => {
                            next = e.sequence + 1;
                            failures = 0;
                            if let Some(Kind::Verdict(v)) = &e.kind {
                                verdict = Verdict::try_from(v.clone()).ok();
                            }
                            on_event(&e);
                        }
                        Err(_) => break,
                    }
                }
            }
            Err(s)
                if s.code() == tonic::Code::NotFound
                    || s.code() == tonic::Code::Unauthenticated =>
            {
                return Err(status_error("watch", s));
            }
            Err(_) => {}
        }
        match client.get_run(pb::GetRunRequest { run_id: run_id.to_string() }).await {
            Ok(run) => {
                let run = run.into_inner();
                let state = run.state();
                if matches!(
                    state,
                    pb::RunState::Succeeded | pb::RunState::Failed | pb::RunState::Cancelled
                ) && next >= run.next_sequence
                {
                    return Ok(Ended { state, verdict });
                }
            }
            Err(s) => {
                failures += 1;
                if failures > 60 {
                    return Err(status_error("watch", s));
                }
            }
        }
        tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    }
}

/// Follows the run, prints every event, and ends with the verdict's line.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut client = args.coordinator.client()?;
    let ended = follow(&mut client, &args.run_id, |e| println!("{}", describe(e))).await?;
    println!("{}", ended.closing_line(&args.run_id));
    Ok(ended.exit_code(args.require))
}
