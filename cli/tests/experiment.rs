//! `cgps experiment` writes only the generated part of its results page: a grid with no tasks
//! trains nothing, so these run the whole command in a moment.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BEGIN: &str = "<!-- generated: begin -->";
const END: &str = "<!-- generated: end -->";

/// A scratch directory of its own under the target directory, holding a spec with no tasks.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("experiment-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("docs")).expect("scratch dir");
    std::fs::write(dir.join("spec.toml"), "max_cost = 100.0\nmethods = [\"cgps\"]\ntask = []\n")
        .expect("spec");
    dir
}

fn experiment(dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cgps"))
        .arg("experiment")
        .arg(dir.join("spec.toml"))
        .arg("--out")
        .arg(dir.join("runs"))
        .arg("--results")
        .arg(dir.join("docs/RESULTS.md"))
        .arg("--check")
        .output()
        .expect("cgps runs")
}

#[test]
fn help_says_what_part_of_the_page_is_written() {
    let out = Command::new(env!("CARGO_BIN_EXE_cgps"))
        .args(["experiment", "--help"])
        .output()
        .expect("cgps runs");
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for needle in [BEGIN, END, "--results", "--out", "--workers", "--task", "--method", "--check"] {
        assert!(help.contains(needle), "experiment --help mentions {needle}:\n{help}");
    }
}

#[test]
fn a_missing_page_is_created_and_hand_written_text_around_the_markers_is_kept() {
    let dir = scratch("kept");
    let page = dir.join("docs/RESULTS.md");
    let out = experiment(&dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let created = std::fs::read_to_string(&page).expect("page created");
    assert!(created.contains(&format!("{BEGIN}\n")) && created.contains(&format!("{END}\n")));
    assert!(created.contains("| task | method | success |"), "{created}");

    let above = "# My results\n\nWritten by hand, with `<!-- generated: end -->` named inline.\n\n";
    let below = "\n## Shipped configs\n\n| config | verdict |\n\n## Discussion\n\nBy hand.";
    // The markers as lines: the created page also names them inline.
    let begin = created.find(&format!("\n{BEGIN}\n")).expect("begin") + 1;
    let end = created.find(&format!("\n{END}\n")).expect("end") + END.len() + 2;
    let edited = format!("{above}{}{below}", &created[begin..end]);
    std::fs::write(&page, &edited).expect("edited");
    let out = experiment(&dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read_to_string(&page).expect("page"), edited);
    assert!(dir.join("docs/results").is_dir(), "the plots' directory");
}

#[test]
fn a_page_without_markers_is_an_error_and_is_left_alone() {
    let dir = scratch("unmarked");
    let page = dir.join("docs/RESULTS.md");
    let text = "# Results\n\n| old | table |\n\n## Discussion\n\nBy hand.\n";
    std::fs::write(&page, text).expect("page");
    let out = experiment(&dir);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(BEGIN), "the error names the marker: {stderr}");
    assert_eq!(std::fs::read_to_string(&page).expect("page"), text);
    assert!(!dir.join("docs/results").exists(), "refused before anything else");
}
