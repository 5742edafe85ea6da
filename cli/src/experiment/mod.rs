//! `cgps experiment`'s parts, one job each; `commands/experiment.rs` wires them.
//!
//! | file | its job |
//! |---|---|
//! | `spec.rs` | the experiment spec: methods, tasks and the plots' cost clamp |
//! | `run.rs` | running: trains one task × method with `cgps train`, or finds its finished run |
//! | `judge.rs` | judging: a run's final policy against the success criteria |
//! | `figure.rs` | plotting: one Figure-1-style plot per task, and the CGPS rollout renders |
//! | `page.rs` | writing: the Markdown of the results page's generated part |
//! | `generated.rs` | the generated part's markers: replaces it and leaves the rest of the page alone |

pub mod figure;
pub mod generated;
pub mod judge;
pub mod page;
pub mod run;
pub mod spec;
