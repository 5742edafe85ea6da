//! The command lines of `deploy/` run for real.
//!
//! The Dockerfile, the compose file and the Kubernetes manifests each start `cgps` with some
//! subcommand, flags and environment. These tests read those command lines out of the deploy
//! files themselves, replace only what cannot exist outside a container (listen addresses, host
//! names, container paths) with loopback ports and scratch paths, and run them against real
//! `cgps` processes: a coordinator, a worker, the health check and `cgps submit --wait`. A
//! renamed flag or environment variable in the binary, or a typo in a deploy file, fails here.
//!
//! Static cross-checks ride along: the ports in probes, Services, scrape configs and
//! annotations must be the ports the processes are told to listen on.
//!
//! The deploy files are read with a YAML parser through accessors that refuse to guess: a
//! missing key or a node of the wrong kind (a number where a string belongs) fails the test.

use std::collections::BTreeMap;
use std::time::Duration;

mod deploy;

use deploy::harness::*;
use deploy::yaml::{Node, Yaml, yaml_doc, yaml_docs};

// ------------------------------------------------------------------------------------------
// Compose
// ------------------------------------------------------------------------------------------

/// `${NAME}`, `${NAME:-default}` and `${NAME:?message}` as compose interpolates them.
fn interpolate(value: &str, vars: &BTreeMap<&str, &str>) -> String {
    let mut out = String::new();
    let mut rest = value;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let end = rest[start..]
            .find('}')
            .map(|e| start + e)
            .unwrap_or_else(|| panic!("unclosed ${{ in {value}"));
        let expr = &rest[start + 2..end];
        let (name, fallback) = match expr.split_once(":-") {
            Some((n, d)) => (n, Some(d)),
            None => (expr.split_once(":?").map_or(expr, |(n, _)| n), None),
        };
        match (vars.get(name), fallback) {
            (Some(v), _) => out.push_str(v),
            (None, Some(d)) => out.push_str(d),
            (None, None) => panic!("compose needs {name} set ({value})"),
        }
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    out
}

struct ComposeService {
    command: Vec<String>,
    env: BTreeMap<String, String>,
    health: Option<Vec<String>>,
}

fn compose_service(compose: &Yaml, name: &str) -> ComposeService {
    let svc =
        compose.at("services").get(name).unwrap_or_else(|| panic!("no compose service {name}"));
    let vars = BTreeMap::from([("CGPS_AUTH_TOKEN", TEST_TOKEN)]);
    let env = svc
        .get("environment")
        .map(|e| {
            e.entries().iter().map(|(k, v)| (k.clone(), interpolate(v.str(), &vars))).collect()
        })
        .unwrap_or_default();
    let health = svc.get("healthcheck").and_then(|h| h.get("test")).map(|t| {
        let test = t.strings();
        assert_eq!(
            test.first().map(String::as_str),
            Some("CMD"),
            "healthcheck of {name} is not exec form"
        );
        test[1..].to_vec()
    });
    // The image's entrypoint is `cgps`; a compose `command` is its arguments.
    let mut command = vec!["cgps".to_string()];
    command.extend(svc.at("command").strings());
    ComposeService { command, env, health }
}

#[test]
fn compose_stack_commands_run_a_job_end_to_end() {
    let compose = yaml_doc(&deploy_file("compose.yaml"));
    let coordinator = compose_service(&compose, "coordinator");
    let worker = compose_service(&compose, "worker");
    let submit = compose_service(&compose, "submit");
    let lo = Loopback::new("compose");

    let c_env = lo.rewrite_env(&coordinator.env);
    let mut c = spawn("compose coordinator", &lo.rewrite_all(&coordinator.command), &c_env, &lo);
    let c_health = lo.rewrite_all(coordinator.health.as_ref().expect("coordinator healthcheck"));
    wait_healthy(&mut c, &c_health, &c_env);

    // Inside compose the worker advertises its container hostname; here that is loopback.
    let mut w_env = lo.rewrite_env(&worker.env);
    w_env.insert("CGPS_ADVERTISE".into(), format!("http://127.0.0.1:{}", lo.worker_grpc));
    let mut w = spawn("compose worker", &lo.rewrite_all(&worker.command), &w_env, &lo);
    let w_health = lo.rewrite_all(worker.health.as_ref().expect("worker healthcheck"));
    wait_healthy(&mut w, &w_health, &w_env);

    let stdout = submit_and_wait(
        &lo.rewrite_all(&submit.command),
        &lo.rewrite_env(&submit.env),
        &mut [&mut c, &mut w],
    );
    assert!(!stdout.trim().is_empty(), "submit printed no run id");
    assert_metrics_served(lo.coordinator_metrics, "coordinator");
    assert_metrics_served(lo.worker_metrics, "worker");

    // The same submit without the token is turned away: the token in the file is load-bearing.
    let mut no_token = lo.rewrite_env(&submit.env);
    no_token.remove("CGPS_AUTH_TOKEN");
    let mut argv = lo.rewrite_all(&submit.command);
    argv.retain(|a| a != "--wait");
    let out = run(&argv, &no_token, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("Unauthenticated"),
        "submit without a token was not refused as unauthenticated: {}\n{stderr}",
        out.status
    );
}

#[test]
fn compose_ports_agree_with_prometheus_and_healthchecks() {
    let compose = yaml_doc(&deploy_file("compose.yaml"));
    let coordinator = compose_service(&compose, "coordinator");
    let worker = compose_service(&compose, "worker");
    let prometheus = yaml_doc(&deploy_file("prometheus/prometheus.yml"));

    let c_grpc = port_of(flag(&coordinator.command, "--listen"));
    let c_metrics = port_of(flag(&coordinator.command, "--metrics-listen"));
    let w_grpc = port_of(flag(&worker.command, "--listen"));
    let w_metrics = port_of(flag(&worker.command, "--metrics-listen"));
    assert_eq!(port_of(&coordinator.health.as_ref().expect("healthcheck")[2]), c_grpc);
    assert_eq!(port_of(&worker.health.as_ref().expect("healthcheck")[2]), w_grpc);
    assert_eq!(flag(&worker.command, "--coordinator"), format!("http://coordinator:{c_grpc}"));
    let published = compose.at("services.coordinator.ports").strings();
    assert!(
        published.iter().all(|p| p.starts_with("127.0.0.1:")),
        "publish on loopback only: {published:?}"
    );
    assert!(published.iter().any(|p| p.ends_with(&format!(":{c_grpc}"))), "{published:?}");
    assert!(
        compose.at("services.worker").get("ports").is_none(),
        "scaled workers must not publish ports"
    );
    assert!(
        compose.at("services.worker").get("container_name").is_none(),
        "scaled workers need no fixed name"
    );

    let jobs = prometheus.at("scrape_configs").seq();
    let job = |name: &str| {
        jobs.iter()
            .find(|j| j.at("job_name").str() == name)
            .unwrap_or_else(|| panic!("no job {name}"))
    };
    let targets = job("cgps-coordinator").at("static_configs").seq()[0].at("targets").strings();
    assert_eq!(targets, vec![format!("coordinator:{c_metrics}")]);
    let sd = &job("cgps-worker").at("dns_sd_configs").seq()[0];
    assert_eq!(sd.at("names").strings(), vec!["worker".to_string()]);
    assert_eq!(sd.at("port").port(), w_metrics);
}

// ------------------------------------------------------------------------------------------
// Dockerfile
// ------------------------------------------------------------------------------------------

#[test]
fn dockerfile_entrypoint_cmd_and_healthcheck_run() {
    let instructions = dockerfile_instructions(&deploy_file("Dockerfile"));
    let entrypoint = json_strings(last_instruction(&instructions, "ENTRYPOINT"));
    assert_eq!(entrypoint, vec!["cgps".to_string()], "the image's entrypoint is the cgps binary");
    let cmd = json_strings(last_instruction(&instructions, "CMD"));
    let healthcheck = last_instruction(&instructions, "HEALTHCHECK");
    let (_, health) = healthcheck.split_once("CMD ").expect("HEALTHCHECK ... CMD [..]");
    let health = json_strings(health);
    let user = last_instruction(&instructions, "USER");
    assert!(
        !user.starts_with("root") && !user.starts_with("0"),
        "the image runs as root: USER {user}"
    );

    let lo = Loopback::new("docker");
    let mut env = lo.rewrite_env(&dockerfile_env(&instructions));
    // The default command serves only with a token (or an explicit --no-auth): `docker run`
    // without one exits and says so.
    let refused = run(
        &lo.rewrite_all(&{
            let mut argv = entrypoint.clone();
            argv.extend(cmd.iter().cloned());
            argv
        }),
        &env,
        Duration::from_secs(30),
    );
    assert!(!refused.status.success(), "the image served without a token");
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--no-auth"), "{refused:?}");
    env.insert("CGPS_AUTH_TOKEN".into(), "image-test-token".into());
    let health = lo.rewrite_all(&health);

    // Nothing listens yet: the health check must fail, or it proves nothing below.
    let down = run(&health, &env, Duration::from_secs(30));
    assert!(!down.status.success(), "{health:?} passed with no server");

    let argv: Vec<String> = entrypoint.into_iter().chain(cmd).collect();
    let mut coordinator = spawn("image default command", &lo.rewrite_all(&argv), &env, &lo);
    wait_healthy(&mut coordinator, &health, &env);
    assert_metrics_served(lo.coordinator_metrics, "coordinator");
}

/// From the line that starts the runtime stage to the end of the file.
fn runtime_stage(text: &str) -> &str {
    let start = text
        .lines()
        .find(|l| l.starts_with("FROM ") && l.ends_with(" AS runtime"))
        .expect("a FROM ... AS runtime line");
    &text[text.find(start).expect("the line is in the text")..]
}

#[test]
fn both_dockerfiles_share_the_runtime_stage_byte_for_byte() {
    let source = deploy_file("Dockerfile");
    let prebuilt = deploy_file("Dockerfile.prebuilt");
    assert_eq!(
        runtime_stage(&prebuilt),
        runtime_stage(&source),
        "deploy/Dockerfile.prebuilt's runtime stage differs from deploy/Dockerfile's"
    );
    // Both hand the runtime stage the binary at the same path of a stage named `builder`.
    for text in [&source, &prebuilt] {
        let instructions = dockerfile_instructions(text);
        assert!(
            instructions.iter().any(|(w, a)| w == "FROM" && a.ends_with(" AS builder")),
            "no builder stage"
        );
    }
    assert!(runtime_stage(&source).contains("COPY --from=builder /out/cgps /usr/local/bin/cgps"));
    assert!(prebuilt.contains("COPY cgps /out/cgps"));
}

// ------------------------------------------------------------------------------------------
// podman
// ------------------------------------------------------------------------------------------

/// The words of the bash array `name=(...)` on one line of `script`.
fn script_array(script: &str, name: &str) -> Vec<String> {
    let prefix = format!("{name}=(");
    let line = script
        .lines()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("no {prefix}...) line"));
    let inner = line[prefix.len()..].strip_suffix(')').expect("the array ends on its line");
    assert!(!inner.contains(['"', '\'', '$']), "{name}: quoting or expansion is not read here");
    inner.split_whitespace().map(str::to_string).collect()
}

#[test]
fn podman_script_runs_the_compose_command_lines() {
    let compose = yaml_doc(&deploy_file("compose.yaml"));
    let script = deploy_file("podman.sh");
    for (service, array) in [("coordinator", "coordinator_args"), ("worker", "worker_args")] {
        let mut argv = vec!["cgps".to_string()];
        argv.extend(script_array(&script, array));
        assert_eq!(argv, compose_service(&compose, service).command, "{service}");
    }
    assert_eq!(
        Some(script_array(&script, "worker_health")),
        compose_service(&compose, "worker").health,
        "the worker's health check"
    );
    // The coordinator's is the image's, which compose repeats.
    let instructions = dockerfile_instructions(&deploy_file("Dockerfile"));
    let healthcheck = last_instruction(&instructions, "HEALTHCHECK");
    let (_, image_health) = healthcheck.split_once("CMD ").expect("HEALTHCHECK ... CMD [..]");
    assert_eq!(Some(json_strings(image_health)), compose_service(&compose, "coordinator").health);
}

// ------------------------------------------------------------------------------------------
// Kubernetes
// ------------------------------------------------------------------------------------------

/// The base manifests by kind and name, plus the example component.
struct Manifests {
    docs: Vec<Yaml>,
    env_config: BTreeMap<String, String>,
    secret: BTreeMap<String, String>,
}

impl Manifests {
    fn load() -> Self {
        let base = yaml_doc(&deploy_file("k8s/base/kustomization.yaml"));
        let component = yaml_doc(&deploy_file("k8s/components/submit-example/kustomization.yaml"));
        let mut docs = Vec::new();
        for (dir, kustomization) in
            [("k8s/base", &base), ("k8s/components/submit-example", &component)]
        {
            for resource in kustomization.at("resources").strings() {
                docs.extend(yaml_docs(&deploy_file(&format!("{dir}/{resource}"))));
            }
        }
        let generator = base.at("configMapGenerator").seq();
        let cgps_env = generator
            .iter()
            .find(|g| g.at("name").str() == "cgps-env")
            .expect("cgps-env generator");
        let env_config = cgps_env
            .at("literals")
            .strings()
            .iter()
            .map(|l| {
                let (k, v) =
                    l.split_once('=').unwrap_or_else(|| panic!("literal without `=`: {l}"));
                (k.to_string(), v.to_string())
            })
            .collect();
        let mut manifests = Self { docs, env_config, secret: BTreeMap::new() };
        manifests.secret = manifests
            .find("Secret", "cgps-auth")
            .at("stringData")
            .entries()
            .iter()
            .map(|(k, v)| (k.clone(), v.str().to_string()))
            .collect();
        manifests
    }

    fn find(&self, kind: &str, name: &str) -> &Yaml {
        self.docs
            .iter()
            .find(|d| d.at("kind").str() == kind && d.at("metadata.name").str() == name)
            .unwrap_or_else(|| panic!("no {kind}/{name} in the manifests"))
    }

    /// A container's environment as the kubelet builds it: `envFrom` the generated ConfigMap,
    /// then `env`, with the downward API answered as for a pod on this machine.
    fn container_env(&self, container: &Yaml) -> BTreeMap<String, String> {
        let mut env = BTreeMap::new();
        if let Some(from) = container.get("envFrom") {
            for source in from.seq() {
                assert_eq!(
                    source.at("configMapRef.name").str(),
                    "cgps-env",
                    "unknown envFrom {source:?}"
                );
                env.extend(self.env_config.clone());
            }
        }
        for var in container.get("env").map(Yaml::seq).unwrap_or_default() {
            let name = var.at("name").str().to_string();
            let value = if let Some(v) = var.get("value") {
                v.str().to_string()
            } else if let Some(field) = var.get("valueFrom").and_then(|f| f.get("fieldRef")) {
                assert_eq!(field.at("fieldPath").str(), "status.podIP");
                "127.0.0.1".to_string()
            } else if let Some(res) = var.get("valueFrom").and_then(|f| f.get("resourceFieldRef")) {
                assert_eq!(res.at("resource").str(), "limits.cpu");
                let limit = container.at("resources.limits.cpu").scalar();
                cpu_ceil(&limit).to_string()
            } else if let Some(key) = var.get("valueFrom").and_then(|f| f.get("secretKeyRef")) {
                assert_eq!(key.at("name").str(), "cgps-auth");
                self.secret.get(key.at("key").str()).expect("the secret key").clone()
            } else {
                panic!("unsupported env source {var:?}");
            };
            let value = expand_k8s(&value, &env);
            env.insert(name, value);
        }
        env
    }
}

/// A CPU quantity rounded up to whole CPUs, as `resourceFieldRef` with divisor 1 reports it.
fn cpu_ceil(quantity: &str) -> u64 {
    match quantity.strip_suffix('m') {
        Some(milli) => milli.parse::<u64>().expect("millicores").div_ceil(1000),
        None => quantity.parse::<f64>().expect("cpus").ceil() as u64,
    }
}

/// Kubernetes `$(VAR)` expansion in `args`, `command` and `env` values.
fn expand_k8s(s: &str, env: &BTreeMap<String, String>) -> String {
    let mut out = s.to_string();
    for (k, v) in env {
        out = out.replace(&format!("$({k})"), v);
    }
    out
}

fn containers<'a>(workload: &'a Yaml, field: &str) -> &'a [Yaml] {
    workload.at("spec.template.spec").get(field).map(Yaml::seq).unwrap_or_default()
}

fn only_container(workload: &Yaml) -> &Yaml {
    let list = containers(workload, "containers");
    assert_eq!(list.len(), 1, "expected one container");
    &list[0]
}

/// A container's full command line: `command` (or the image's `cgps` entrypoint) + `args`.
fn container_argv(container: &Yaml, env: &BTreeMap<String, String>) -> Vec<String> {
    let mut argv = match container.get("command") {
        Some(c) => c.strings(),
        None => vec!["cgps".to_string()],
    };
    argv.extend(container.get("args").map(Yaml::strings).unwrap_or_default());
    argv.iter().map(|a| expand_k8s(a, env)).collect()
}

fn probe_command(container: &Yaml, probe: &str) -> Vec<String> {
    container.at(&format!("{probe}.exec.command")).strings()
}

fn named_port(container: &Yaml, name: &str) -> u16 {
    container
        .at("ports")
        .seq()
        .iter()
        .find(|p| p.at("name").str() == name)
        .map(|p| p.at("containerPort").port())
        .unwrap_or_else(|| panic!("no container port {name}"))
}

#[test]
fn kubernetes_manifests_run_a_job_end_to_end() {
    let m = Manifests::load();
    let lo = Loopback::new("k8s");
    lo.write_token(m.secret.get("token").expect("a token in the Secret"));

    let coordinator = only_container(m.find("StatefulSet", "cgps-coordinator"));
    let c_env = lo.rewrite_env(&m.container_env(coordinator));
    let c_argv = lo.rewrite_all(&container_argv(coordinator, &m.container_env(coordinator)));
    let mut c = spawn("k8s coordinator", &c_argv, &c_env, &lo);
    wait_healthy(&mut c, &lo.rewrite_all(&probe_command(coordinator, "livenessProbe")), &c_env);

    let worker = only_container(m.find("Deployment", "cgps-worker"));
    let w_env_raw = m.container_env(worker);
    let w_env = lo.rewrite_env(&w_env_raw);
    let mut w =
        spawn("k8s worker", &lo.rewrite_all(&container_argv(worker, &w_env_raw)), &w_env, &lo);
    wait_healthy(&mut w, &lo.rewrite_all(&probe_command(worker, "livenessProbe")), &w_env);

    let job = m.find("Job", "cgps-submit-example");
    for init in containers(job, "initContainers") {
        let env = m.container_env(init);
        let out = run(
            &lo.rewrite_all(&container_argv(init, &env)),
            &lo.rewrite_env(&env),
            Duration::from_secs(60),
        );
        assert!(
            out.status.success(),
            "init container {:?} failed: {}",
            init.at("name"),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let submit = only_container(job);
    let s_env = m.container_env(submit);
    let s_argv = lo.rewrite_all(&container_argv(submit, &s_env));
    let stdout = submit_and_wait(&s_argv, &lo.rewrite_env(&s_env), &mut [&mut c, &mut w]);
    assert!(
        stdout.contains(flag(&s_argv, "--run-id")),
        "submit did not print the run id: {stdout}"
    );

    // A retried Job pod submits the same run id again: it must attach, not fail.
    let again = submit_and_wait(&s_argv, &lo.rewrite_env(&s_env), &mut [&mut c, &mut w]);
    assert!(
        again.contains(flag(&s_argv, "--run-id")),
        "resubmission did not print the run id: {again}"
    );

    // The checkpoints went where the PersistentVolumeClaim is mounted.
    let run_dir = lo.path("data/runs").join(flag(&s_argv, "--run-id"));
    assert!(
        run_dir.is_dir(),
        "no checkpoint directory {} under the data volume",
        run_dir.display()
    );

    assert_metrics_served(lo.coordinator_metrics, "coordinator");
    assert_metrics_served(lo.worker_metrics, "worker");
}

#[test]
fn kubernetes_ports_agree_with_probes_services_and_annotations() {
    let m = Manifests::load();
    let service = m.find("Service", "cgps-coordinator");
    for (kind, name) in [("StatefulSet", "cgps-coordinator"), ("Deployment", "cgps-worker")] {
        let workload = m.find(kind, name);
        let container = only_container(workload);
        let argv = container_argv(container, &m.container_env(container));
        let grpc = port_of(flag(&argv, "--listen"));
        let metrics = port_of(flag(&argv, "--metrics-listen"));
        assert_eq!(named_port(container, "grpc"), grpc, "{name}: grpc containerPort");
        assert_eq!(named_port(container, "metrics"), metrics, "{name}: metrics containerPort");
        assert_eq!(container.at("readinessProbe.grpc.port").port(), grpc, "{name}");
        assert_eq!(
            port_of(&probe_command(container, "livenessProbe")[2]),
            grpc,
            "{name}: liveness"
        );
        let annotations = workload.at("spec.template.metadata.annotations");
        let annotation = |key: &str| annotations.get(key).map(Yaml::str).unwrap_or_default();
        assert_eq!(annotation("prometheus.io/scrape"), "true", "{name}");
        assert_eq!(annotation("prometheus.io/port").parse::<u16>().ok(), Some(metrics), "{name}");
        assert!(
            container.at("resources").get("limits").is_some()
                && container.at("resources").get("requests").is_some()
        );
    }
    let coordinator = only_container(m.find("StatefulSet", "cgps-coordinator"));
    let c_argv = container_argv(coordinator, &m.container_env(coordinator));
    let c_grpc = port_of(flag(&c_argv, "--listen"));
    let service_port = service
        .at("spec.ports")
        .seq()
        .iter()
        .find(|p| p.at("name").str() == "grpc")
        .map(|p| p.at("port").port())
        .expect("the Service's grpc port");
    let url = format!("http://{}:{service_port}", service.at("metadata.name").str());
    let worker = only_container(m.find("Deployment", "cgps-worker"));
    let w_argv = container_argv(worker, &m.container_env(worker));
    assert_eq!(
        flag(&w_argv, "--coordinator"),
        url,
        "workers register at the coordinator's Service"
    );
    let submit = only_container(m.find("Job", "cgps-submit-example"));
    assert_eq!(flag(&container_argv(submit, &m.container_env(submit)), "--coordinator"), url);
    assert_eq!(service_port, c_grpc);
    assert_eq!(
        flag(&c_argv, "--data-dir"),
        coordinator.at("volumeMounts").seq()[0].at("mountPath").str()
    );
}

// ------------------------------------------------------------------------------------------
// The helpers themselves
// ------------------------------------------------------------------------------------------

#[test]
fn compose_interpolation_and_cpu_quantities_read_as_their_tools_do() {
    assert_eq!(cpu_ceil("500m"), 1);
    assert_eq!(cpu_ceil("2"), 2);
    assert_eq!(interpolate("${A:-x}/${B:?need B}", &BTreeMap::from([("B", "y")])), "x/y");
}

#[test]
fn yaml_reads_refuse_what_they_were_not_asked_for() {
    let d = yaml_doc("a: \"1\"\nport: 9100\nlist: [x, 'y z']\n");
    assert_eq!(d.at("a").str(), "1");
    assert_eq!(d.at("port").port(), 9100);
    assert_eq!(d.at("list").strings(), vec!["x", "y z"]);
    assert_eq!(yaml_docs("a: 1\n---\nb: 2\n").len(), 2);
    fn refused<T>(read: impl FnOnce() -> T + std::panic::UnwindSafe) -> bool {
        std::panic::catch_unwind(read).is_err()
    }
    assert!(refused(|| yaml_doc("a: 1\na: 2\n")), "a duplicate key");
    assert!(refused(|| yaml_doc("a: 1\n---\nb: 2\n")), "two documents for one");
    assert!(refused(|| yaml_doc("port: 9100\n").at("port").str().len()), "a number");
    assert!(refused(|| yaml_doc("port: \"9100\"\n").at("port").port()), "a string port");
    assert!(refused(|| yaml_doc("a: [x]\n").at("a.b").clone()), "a missing key");
    assert!(refused(|| yaml_doc("a: {b: c}\n").at("a").strings()), "a map as a list");
}
