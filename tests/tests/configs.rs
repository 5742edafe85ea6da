//! Every shipped run config parses and validates; a typo anywhere is an error naming it.
//! (Experiment grids such as `figure1.toml`, which list run configs, are `cgps experiment`'s.)

use cgps_coordinator::RunConfig;

fn shipped() -> Vec<std::path::PathBuf> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut files = Vec::new();
    for dir in [root.clone(), root.join("test")] {
        for e in std::fs::read_dir(&dir).expect("configs dir").flatten() {
            if e.path().extension().is_some_and(|x| x == "toml") && !is_experiment_grid(&e.path()) {
                files.push(e.path());
            }
        }
    }
    files.sort();
    files
}

/// An experiment grid has a `methods` list and an array of `[[task]]` entries naming configs.
fn is_experiment_grid(path: &std::path::Path) -> bool {
    let text = std::fs::read_to_string(path).expect("readable");
    let table: toml::Table =
        toml::from_str(&text).unwrap_or_else(|e| panic!("{}: not TOML: {e}", path.display()));
    table.contains_key("methods") && table.get("task").is_some_and(|t| t.is_array())
}

#[test]
fn every_shipped_config_parses_and_validates() {
    let files = shipped();
    assert!(
        files.iter().any(|f| f.ends_with("swimmer.toml"))
            && files.iter().any(|f| f.ends_with("walker.toml"))
    );
    for f in files {
        let text = std::fs::read_to_string(&f).expect("readable");
        let config = RunConfig::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        // The resolved form (what a run directory's config.toml holds) parses to the same run.
        let again = RunConfig::parse(&config.to_toml())
            .unwrap_or_else(|e| panic!("{} resolved: {e}", f.display()));
        assert_eq!(again.to_toml(), config.to_toml(), "{}", f.display());
    }
}

#[test]
fn a_typo_in_a_shipped_config_names_the_field() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/swimmer.toml"),
    )
    .expect("readable");
    let e = RunConfig::parse(&text.replace("samples_per_condition", "samples_per_conditon"))
        .expect_err("typo");
    assert!(e.field.starts_with("config.cgps"), "{e}");
    assert!(e.reason.contains("samples_per_conditon"), "{e}");
}
