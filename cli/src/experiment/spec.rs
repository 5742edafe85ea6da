//! The experiment spec file (see `configs/figure1.toml`): the methods to compare, the tasks to
//! run them on, and the cost above which the plots clamp.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use cgps_core::cgps::Algorithm;
use serde::Deserialize;

/// Every method a spec or `--method` can name.
pub const ALL_METHODS: [Algorithm; 7] = [
    Algorithm::Cgps,
    Algorithm::NoConstraint,
    Algorithm::CostWeightedRegression,
    Algorithm::Dagger,
    Algorithm::Isgps,
    Algorithm::IsgpsAdapted,
    Algorithm::Vgps,
];

/// A method by its config name (`cgps`, `dagger`, ...), for `--method`.
pub fn parse_method(s: &str) -> Result<Algorithm, String> {
    ALL_METHODS.iter().copied().find(|a| a.name() == s).ok_or_else(|| {
        let names: Vec<_> = ALL_METHODS.iter().map(|a| a.name()).collect();
        format!("unknown method {s:?}; one of {}", names.join(", "))
    })
}

/// The spec file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    #[serde(default)]
    section: Option<String>,
    max_cost: f64,
    methods: Vec<String>,
    task: Vec<TaskFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskFile {
    name: String,
    config: PathBuf,
}

/// A checked spec.
#[derive(Debug)]
pub struct Spec {
    /// The experiment's own part of a results page that holds several (its markers are
    /// `<!-- generated: SECTION begin -->` and `... end -->`). Such an experiment is about
    /// generalization: its page gives every method's task test on every training and held-out
    /// condition. None: the page's one generated part, in Figure 1's form.
    pub section: Option<String>,
    /// Plots clamp costs above this (a policy that fell or diverged); finite and > 0.
    pub max_cost: f64,
    /// The methods to compare, in the spec's order (the table's and the plots' order).
    pub methods: Vec<Algorithm>,
    /// The tasks, in the spec's order.
    pub tasks: Vec<Task>,
}

/// One task of the grid.
#[derive(Debug)]
pub struct Task {
    /// A short name, used for directories, plot files and the table.
    pub name: String,
    /// The run config: the spec's `config` joined to the spec's directory.
    pub config: PathBuf,
}

impl Spec {
    /// Reads and checks the spec at `path`.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text, path.parent().unwrap_or(Path::new(".")))
            .with_context(|| format!("{}", path.display()))
    }

    /// Parses and checks a spec's text; its tasks' configs are relative to `base`.
    fn parse(text: &str, base: &Path) -> anyhow::Result<Self> {
        let file: SpecFile = toml::from_str(text)?;
        if let Some(s) = &file.section
            && (s.is_empty() || !s.chars().all(|c| c.is_ascii_alphanumeric() || c == '-'))
        {
            bail!("section must be letters, digits and '-', got {s:?}");
        }
        if !(file.max_cost.is_finite() && file.max_cost > 0.0) {
            bail!("max_cost must be a finite value > 0");
        }
        let methods = file
            .methods
            .iter()
            .map(|m| parse_method(m).map_err(anyhow::Error::msg))
            .collect::<anyhow::Result<_>>()
            .context("methods")?;
        let tasks = file
            .task
            .into_iter()
            .map(|t| Task { name: t.name, config: base.join(t.config) })
            .collect();
        Ok(Spec { section: file.section, max_cost: file.max_cost, methods, tasks })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = "max_cost = 1e4\nmethods = [\"dagger\", \"cgps\"]\n\
        [[task]]\nname = \"swimmer-5\"\nconfig = \"swimmer-5.toml\"\n";

    #[test]
    fn a_spec_keeps_its_order_and_finds_its_configs_beside_it() {
        let spec = Spec::parse(SPEC, Path::new("configs")).expect("parses");
        assert_eq!(spec.max_cost, 1e4);
        assert_eq!(spec.methods, [Algorithm::Dagger, Algorithm::Cgps]);
        assert_eq!(spec.tasks.len(), 1);
        assert_eq!(spec.tasks[0].name, "swimmer-5");
        assert_eq!(spec.tasks[0].config, Path::new("configs/swimmer-5.toml"));
        assert_eq!(spec.section, None);
        let spec =
            Spec::parse(&format!("section = \"figure3\"\n{SPEC}"), Path::new(".")).expect("");
        assert_eq!(spec.section.as_deref(), Some("figure3"));
        for bad in ["", "a b", "x-->"] {
            let e =
                Spec::parse(&format!("section = {bad:?}\n{SPEC}"), Path::new(".")).expect_err(bad);
            assert!(e.to_string().contains("section"), "{e}");
        }
    }

    #[test]
    fn a_bad_clamp_an_unknown_method_or_a_typo_is_an_error() {
        let base = Path::new(".");
        for max_cost in ["0.0", "-1.0", "nan", "inf"] {
            let text = SPEC.replace("1e4", max_cost);
            let e = Spec::parse(&text, base).expect_err(max_cost);
            assert!(e.to_string().contains("max_cost"), "{e}");
        }
        let e = Spec::parse(&SPEC.replace("\"dagger\"", "\"daggr\""), base).expect_err("method");
        assert!(format!("{e:#}").contains("unknown method \"daggr\"; one of cgps,"), "{e:#}");
        let e = Spec::parse(&SPEC.replace("max_cost", "max_costs"), base).expect_err("typo");
        assert!(format!("{e:#}").contains("max_costs"), "{e:#}");
    }
}
