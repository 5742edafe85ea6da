//! The versioned policy format: bitwise round trips, and load errors that name the problem;
//! the parts every decoder builds, checked by one function that names the bad field.

use cgps_core::policy::{
    GaussianMlpPolicy, LayerParts, Mirror, POLICY_FORMAT_VERSION, PolicyConfig, PolicyParts,
};
use cgps_core::rng::{StreamPurpose, stream};
use cgps_core::{CoreError, PolicyLinearization};
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;

fn policy() -> GaussianMlpPolicy {
    let mut rng = stream(3, 0, 0, StreamPurpose::PolicyInit);
    let config = PolicyConfig { hidden: vec![7, 4], ..PolicyConfig::default() };
    let mut p = GaussianMlpPolicy::new(&config, 6, 3, vec![5, 1, 2, 0], &mut rng).expect("policy");
    // Awkward values: tiny, huge, negative zero, many significant digits.
    let theta = p.params().map(|v| v * rng.random_range(1e-3..1e3) + 1.0 / 3.0);
    let mut theta = theta;
    theta[0] = -0.0;
    theta[1] = 1e-300;
    theta[2] = 1.7976931348623157e308 / 1e10;
    p.set_params(&theta).expect("params");
    p.set_sigma_diag(DVector::from_vec(vec![0.1, std::f64::consts::PI, 1e-4])).expect("sigma");
    let states = DMatrix::from_fn(50, 6, |i, j| (i * j) as f64 / 7.0 - 3.0);
    p.refit_normalization(&states).expect("normalization");
    p
}

fn bits(p: &GaussianMlpPolicy) -> Vec<u64> {
    let (mean, std) = p.normalization();
    p.params()
        .iter()
        .chain(p.sigma_diag().iter())
        .chain(mean.iter())
        .chain(std.iter())
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn save_and_load_round_trip_bitwise() {
    let p = policy();
    let back = GaussianMlpPolicy::from_bytes(&p.to_bytes()).expect("load");
    assert_eq!(bits(&p), bits(&back));
    assert_eq!(p, back);

    let path = std::env::temp_dir().join(format!("cgps-policy-{}.json", std::process::id()));
    p.save(&path).expect("save");
    let loaded = GaussianMlpPolicy::load(&path).expect("load");
    std::fs::remove_file(&path).expect("cleanup");
    assert_eq!(bits(&p), bits(&loaded));

    // The serde form (checkpoints, jobs) is the same versioned layout.
    let json = serde_json::to_string(&p).expect("serialize");
    assert!(json.contains("\"format\":\"cgps-policy\""));
    let de: GaussianMlpPolicy = serde_json::from_str(&json).expect("deserialize");
    assert_eq!(bits(&p), bits(&de));
}

fn load_err(text: &str) -> String {
    match GaussianMlpPolicy::from_bytes(text.as_bytes()) {
        Err(CoreError::Format { what, reason }) => {
            assert_eq!(what, "policy");
            reason
        }
        other => panic!("expected a format error, got {other:?}"),
    }
}

/// The saved JSON with one edit applied to its value.
fn edited(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_slice(&policy().to_bytes()).expect("json");
    edit(&mut v);
    v.to_string()
}

#[test]
fn corrupt_truncated_and_wrong_version_files_name_the_problem() {
    let good = String::from_utf8(policy().to_bytes()).expect("utf8");
    assert!(load_err(&good[..good.len() / 2]).contains("not valid JSON"));
    assert!(load_err("").contains("not valid JSON"));
    assert!(load_err("[1, 2]").contains("bad magic"));
    assert!(
        load_err(&edited(|v| v["format"] = "onnx".into()))
            .contains("bad magic: format is \"onnx\"")
    );
    let version = load_err(&edited(|v| v["version"] = 2.into()));
    assert!(version.contains("unsupported version 2"), "{version}");
    assert_eq!(POLICY_FORMAT_VERSION, 1);
    assert!(load_err(&edited(|v| v["activation"] = "relu".into())).contains("activation"));
    let shape = load_err(&edited(|v| v["layers"][1]["cols"] = 8.into()));
    assert!(shape.contains("layers[1] is 4x8, expected"), "{shape}");
    let entries = load_err(&edited(|v| {
        v["layers"][0]["weight"].as_array_mut().expect("array").pop();
    }));
    assert!(entries.contains("layers[0].weight has 27 entries, expected 28"), "{entries}");
    let last = load_err(&edited(|v| v["action_dim"] = 2.into()));
    assert!(last.contains("sigma has 3 entries, expected 2"), "{last}");
    assert!(
        load_err(&edited(|v| v["sigma"][1] = (-1.0).into())).contains("sigma[1] = -1 is not > 0")
    );
    assert!(load_err(&edited(|v| v["input_std"][0] = 0.0.into())).contains("input_std[0]"));
    assert!(load_err(&edited(|v| v["input_indices"][0] = 6.into())).contains("out of range"));
    assert!(load_err(&edited(|v| v["extra"] = 1.into())).contains("unknown field"));
    // JSON has no NaN; an overflowing number is the way a non-finite weight arrives.
    let overflow = good.replacen("\"bias\": [", "\"bias\": [1e999, ", 1);
    assert!(load_err(&overflow).contains("not valid JSON"), "{}", load_err(&overflow));
    let null_weight = edited(|v| v["layers"][0]["weight"][3] = serde_json::Value::Null);
    assert!(load_err(&null_weight).contains("invalid field"));

    let missing = GaussianMlpPolicy::load("/nonexistent/dir/policy.json");
    assert!(matches!(missing, Err(CoreError::Io { .. })), "{missing:?}");
}

#[test]
fn policy_rejects_bad_construction_and_parameters() {
    let mut rng = stream(0, 0, 0, StreamPurpose::PolicyInit);
    let config = PolicyConfig::default();
    let bad_index = GaussianMlpPolicy::new(&config, 4, 2, vec![0, 4], &mut rng);
    assert!(matches!(bad_index, Err(CoreError::InvalidParameter { .. })), "{bad_index:?}");
    let repeated = GaussianMlpPolicy::new(&config, 4, 2, vec![1, 1], &mut rng);
    assert!(matches!(repeated, Err(CoreError::InvalidParameter { .. })), "{repeated:?}");
    let none = GaussianMlpPolicy::new(&config, 4, 2, vec![], &mut rng);
    assert!(matches!(none, Err(CoreError::Empty { .. })), "{none:?}");
    let no_hidden = PolicyConfig { hidden: vec![], ..PolicyConfig::default() };
    assert!(GaussianMlpPolicy::new(&no_hidden, 4, 2, vec![0], &mut rng).is_err());
    let bad_std = PolicyConfig { min_std: 2.0, init_std: 1.0, ..PolicyConfig::default() };
    assert!(bad_std.validate().is_err());
    assert!(serde_json::from_str::<PolicyConfig>(r#"{"hiden": [5]}"#).is_err());
    let parsed: PolicyConfig = serde_json::from_str(r#"{"hidden": [50]}"#).expect("config");
    assert_eq!(parsed.hidden, vec![50]);

    let mut p = GaussianMlpPolicy::new(&config, 4, 2, vec![0, 2, 3], &mut rng).expect("policy");
    assert_eq!(p.num_params(), 3 * 10 + 10 + 10 * 2 + 2);
    assert_eq!(p.input_indices(), &[0, 2, 3]);
    let before = p.clone();
    assert!(p.set_params(&DVector::zeros(5)).is_err());
    let mut nan = p.params();
    nan[4] = f64::NAN;
    assert!(matches!(p.set_params(&nan), Err(CoreError::NonFinite { .. })));
    assert!(p.set_sigma_diag(DVector::from_vec(vec![1.0, 0.0])).is_err());
    assert_eq!(p, before, "rejected updates leave the policy unchanged");
}

#[test]
fn from_parts_names_the_bad_field_by_its_path() {
    let good = policy();
    let file: serde_json::Value = serde_json::from_slice(&good.to_bytes()).expect("json");
    let layers = file["layers"]
        .as_array()
        .expect("layers")
        .iter()
        .map(|l| LayerParts {
            rows: l["rows"].as_u64().expect("rows") as usize,
            cols: l["cols"].as_u64().expect("cols") as usize,
            weight: serde_json::from_value(l["weight"].clone()).expect("weight"),
            bias: serde_json::from_value(l["bias"].clone()).expect("bias"),
        })
        .collect();
    let floats = |k: &str| -> Vec<f64> { serde_json::from_value(file[k].clone()).expect(k) };
    let parts = PolicyParts {
        state_dim: good.state_dim(),
        action_dim: good.action_dim(),
        input_indices: good.input_indices().to_vec(),
        input_mean: floats("input_mean"),
        input_std: floats("input_std"),
        layers,
        sigma: floats("sigma"),
        min_std: good.min_std(),
        mirror: None,
    };
    assert_eq!(GaussianMlpPolicy::from_parts(parts.clone()).expect("the saved parts"), good);
    let field_of = |edit: &dyn Fn(&mut PolicyParts)| {
        let mut p = parts.clone();
        edit(&mut p);
        match GaussianMlpPolicy::from_parts(p) {
            Err(CoreError::InvalidParameter { name, .. }) => name,
            other => panic!("expected an invalid parameter, got {other:?}"),
        }
    };
    assert_eq!(field_of(&|p| p.sigma[1] = -1.0), "sigma[1]");
    assert_eq!(
        field_of(&|p| {
            p.input_std.pop();
        }),
        "input_std"
    );
    assert_eq!(field_of(&|p| p.layers[1].bias[0] = f64::NAN), "layers[1].bias[0]");
    assert_eq!(field_of(&|p| p.layers[1].cols += 1), "layers[1]");
    assert_eq!(field_of(&|p| p.input_indices[0] = 99), "input_indices");
    assert_eq!(field_of(&|p| p.min_std = 0.0), "min_std");
    let swap = Mirror { switch: 0, state: vec![0, 2, 1, 3, 4, 5], action: vec![0, 0] };
    assert_eq!(field_of(&|p| p.mirror = Some(swap.clone())), "mirror.action");
}
