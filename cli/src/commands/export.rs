//! `cgps export`: download a run's policy.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cgps_core::policy::GaussianMlpPolicy;
use cgps_proto::pb;

use crate::connect::{CoordinatorArgs, status_error};

/// Download a run's current policy and save it in the versioned policy format
/// (`cgps-policy` version 1, JSON).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run's id.
    pub run_id: String,
    /// Where to write the policy.
    #[arg(long, default_value = "policy.json")]
    pub out: PathBuf,
    #[command(flatten)]
    pub coordinator: CoordinatorArgs,
}

/// Fetches the policy of `run_id`, checked like a policy file.
pub async fn fetch(
    client: &mut pb::coordinator_client::CoordinatorClient<cgps_proto::client::AuthChannel>,
    run_id: &str,
) -> anyhow::Result<(u64, GaussianMlpPolicy)> {
    let resp = client
        .get_policy(pb::GetPolicyRequest { run_id: run_id.to_string() })
        .await
        .map_err(|s| status_error("get policy", s))?
        .into_inner();
    let policy = resp.policy.context("the coordinator answered without a policy")?;
    let policy = GaussianMlpPolicy::try_from(policy)
        .map_err(|e| anyhow::anyhow!("the policy is malformed: {e}"))?;
    Ok((resp.iteration, policy))
}

/// Writes the policy file.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut client = args.coordinator.client()?;
    let (iteration, policy) = fetch(&mut client, &args.run_id).await?;
    policy.save(&args.out)?;
    println!("{}: policy after {iteration} iterations", args.out.display());
    Ok(ExitCode::SUCCESS)
}
