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
    assert!(text.contains("hidden = [10]"));
    let e = RunConfig::parse(&text.replace("hidden = [10]", "hiden = [10]")).expect_err("typo");
    assert_eq!(e.field, "config.cgps.policy.hiden", "{e}");
    assert!(e.reason.contains("hiden"), "{e}");
}

/// A config that names only its task and its policy takes its robot's validated settings;
/// what it names itself wins, field by field, and arrays are replaced, not merged.
#[test]
fn a_config_that_names_only_its_task_and_policy_gets_its_robots_validated_defaults() {
    let minimal = |kind: &str, extra: &str| {
        format!(
            "[task.robot]\nkind = \"{kind}\"\n[[task.train]]\ninitial = {{ seed = 1 }}\n\
             [cgps.policy]\nhidden = [7]\n{extra}"
        )
    };
    let swimmer = RunConfig::parse(&minimal("swimmer", "")).expect("parses");
    assert_eq!(swimmer.cgps.iterations, 120);
    assert_eq!(swimmer.cgps.samples_per_condition, 30);
    assert_eq!(swimmer.cgps.cost_schedule.initial_scale, 2e3);
    assert_eq!(swimmer.cgps.duals.initial_lambda, 1.0);
    assert_eq!(swimmer.cgps.fit.l2, 1e-4);
    assert_eq!(swimmer.cgps.policy.hidden, vec![7]);
    assert!(swimmer.cgps.tube.is_none());
    let walker = RunConfig::parse(&minimal("walker", "")).expect("parses");
    assert_eq!(walker.cgps.iterations, 50);
    assert_eq!(walker.cgps.duals.eta, 30.0);
    assert_eq!(walker.cgps.cost_schedule.factor, 1.0);
    assert_eq!(walker.cgps.fit.max_iterations, 20);
    assert!(walker.cgps.tube.is_some_and(|t| t.std_floor == 0.3));
    // The config's own values win, one field at a time: the rest of the section stays.
    let own =
        RunConfig::parse(&minimal("swimmer", "[cgps.duals]\neta = 2.5\n[cgps]\niterations = 3\n"))
            .expect("parses");
    assert_eq!((own.cgps.duals.eta, own.cgps.duals.initial_lambda), (2.5, 1.0));
    assert_eq!((own.cgps.iterations, own.cgps.samples_per_condition), (3, 30));
    // A typo is still an error, inside a defaulted section too.
    let typo = RunConfig::parse(&minimal("walker", "[cgps.tube]\nradios = 2\n")).expect_err("typo");
    assert_eq!(typo.field, "config.cgps.tube.radios", "{typo}");
    // Defaults never change the library's own: CgpsConfig::default() is untouched.
    assert_eq!(cgps_core::cgps::CgpsConfig::default().iterations, 50);
    assert_eq!(cgps_core::cgps::CgpsConfig::default().samples_per_condition, 10);
}

/// The README's configs are short and lean on the defaults, yet they are the same runs as
/// the Figure 1 configs whose verdicts docs/RESULTS.md reports.
#[test]
fn the_readme_configs_are_the_figure_1_runs() {
    let parse = |name: &str| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs").join(name);
        RunConfig::parse(&std::fs::read_to_string(&path).expect("readable")).expect("parses")
    };
    assert_eq!(parse("swimmer.toml").to_toml(), parse("swimmer-10.toml").to_toml());
    assert_eq!(parse("walker.toml").to_toml(), parse("walker-10.toml").to_toml());
}

/// Every shipped config in `configs/` (not the tests' own) is presented as working, so each
/// is listed in docs/RESULTS.md's table of shipped configs with its measured verdict and the
/// fingerprint of the resolved config it was measured with. A config (or a default) changed
/// since its verdict was measured no longer matches, and this fails until it is measured
/// again.
#[test]
fn every_shipped_config_has_a_measured_verdict_for_what_it_resolves_to_today() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let results = std::fs::read_to_string(root.join("docs/RESULTS.md")).expect("RESULTS.md");
    let section = results
        .split("## Shipped configs")
        .nth(1)
        .expect("docs/RESULTS.md has a section \"Shipped configs\"");
    let rows: Vec<Vec<String>> = section
        .lines()
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| `configs/"))
        .map(|l| l.split('|').map(|c| c.trim().trim_matches('`').to_string()).collect())
        .collect();
    let mut listed = 0;
    for f in shipped().into_iter().filter(|f| !f.parent().is_some_and(|d| d.ends_with("test"))) {
        let name = format!("configs/{}", f.file_name().and_then(|n| n.to_str()).expect("name"));
        let row = rows
            .iter()
            .find(|r| r.get(1) == Some(&name))
            .unwrap_or_else(|| panic!("{name} is not in docs/RESULTS.md's shipped configs"));
        let config =
            RunConfig::parse(&std::fs::read_to_string(&f).expect("readable")).expect("parses");
        assert_eq!(
            row[2],
            config.fingerprint(),
            "{name}: its verdict was measured on another resolved config (`cgps config {name}` \
             prints today's fingerprint)"
        );
        let verdict = row[3].to_lowercase();
        assert!(
            verdict.starts_with("solves") || verdict.starts_with("does not solve"),
            "{name}: the verdict column says \"solves\" or \"does not solve\": {}",
            row[3]
        );
        listed += 1;
    }
    assert!(listed >= 6, "swimmer, walker and the four Figure 1 configs");
}

/// The example in docs/sim.md of a config for evaluating a policy on conditions of one's own
/// choosing parses, and names the terrains, slope and push it says it does.
#[test]
fn the_documented_held_out_example_is_a_valid_config() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let doc = std::fs::read_to_string(root.join("docs/sim.md")).expect("docs/sim.md");
    let start = doc.find("# my-terrains.toml\n").expect("the example is in docs/sim.md");
    let text = &doc[start..start + doc[start..].find("```").expect("its block ends")];
    let config = RunConfig::parse(text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    let test = &config.task.test;
    assert_eq!(test.len(), 3, "{text}");
    let seeds: Vec<_> = test
        .iter()
        .filter_map(|c| match &c.terrain {
            cgps_sim::TerrainSpec::Uneven(p) => Some((p.seed, p.max_slope_deg)),
            cgps_sim::TerrainSpec::Flat => None,
        })
        .collect();
    assert_eq!(seeds, [(1234, 10.0), (99, 5.0)]);
    let push = test[2].push.expect("the third is a push");
    assert_eq!((push.force, push.at_step, test[2].initial.gait_steps), (-300.0, 50, 133));
}
