//! The deployment files scrape and probe what the server serves: the Prometheus config, the
//! K8s manifests, the compose file, the Dockerfile and the shipped TOML all name the ports
//! of `ServiceConfig::default()` and the metrics path the HTTP router mounts.

use keygrasp::service::metrics::METRICS_PATH;
use keygrasp::service::ServiceConfig;
use std::path::Path;

fn read(rel: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The value after `key:` on every line that has it (YAML scalars, quotes and flow-map
/// braces stripped): enough for these flat files without a YAML parser.
fn values_of(text: &str, key: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let line = line.split(" #").next().unwrap_or("");
        let mut rest = line;
        while let Some(at) = rest.find(key) {
            let before = rest[..at].chars().last();
            let after = &rest[at + key.len()..];
            if before.is_none_or(|c| c == ' ' || c == '{' || c == ',' || c == '-')
                && after.starts_with(':')
            {
                let value = after[1..]
                    .trim_start()
                    .split([',', '}'])
                    .next()
                    .unwrap_or("")
                    .trim()
                    .trim_matches('"')
                    .to_string();
                out.push(value);
            }
            rest = after;
        }
    }
    out
}

fn ports() -> (u16, u16) {
    let config = ServiceConfig::default();
    (config.grpc_addr.port(), config.http_addr.port())
}

#[test]
fn the_shipped_toml_keeps_the_default_ports() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/keygrasp.toml");
    let shipped = ServiceConfig::load(Some(&path)).expect("config/keygrasp.toml loads");
    assert_eq!(
        (shipped.grpc_addr.port(), shipped.http_addr.port()),
        ports()
    );
}

#[test]
fn prometheus_scrapes_the_http_port_and_metrics_path() {
    let (_, http) = ports();
    let text = read("deploy/prometheus/prometheus.yml");
    let paths = values_of(&text, "metrics_path");
    assert_eq!(paths, vec![METRICS_PATH.to_string()], "{text}");
    let targets: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("targets:"))
        .flat_map(|l| l.split('"').skip(1).step_by(2))
        .collect();
    assert!(!targets.is_empty(), "no scrape target in {text}");
    for target in targets {
        let port = target.rsplit_once(':').map(|(_, p)| p);
        assert_eq!(
            port,
            Some(http.to_string().as_str()),
            "target {target} is not the HTTP port"
        );
    }
}

#[test]
fn kubernetes_annotations_ports_and_probes_match_the_server() {
    let (grpc, http) = ports();
    let text = read("deploy/k8s/deployment.yaml");
    assert_eq!(
        values_of(&text, "prometheus.io/port"),
        vec![http.to_string()]
    );
    assert_eq!(
        values_of(&text, "prometheus.io/path"),
        vec![METRICS_PATH.to_string()]
    );
    assert_eq!(values_of(&text, "prometheus.io/scrape"), vec!["true"]);
    // Container ports, by name.
    let mut container_ports = Vec::new();
    for line in text.lines().filter(|l| l.contains("containerPort")) {
        let name = values_of(line, "name");
        let port = values_of(line, "containerPort");
        container_ports.push((name[0].clone(), port[0].clone()));
    }
    assert_eq!(
        container_ports,
        vec![
            ("grpc".to_string(), grpc.to_string()),
            ("http".to_string(), http.to_string())
        ]
    );
    // Every probe talks gRPC health to the gRPC port.
    let probe_ports: Vec<String> = text
        .lines()
        .filter(|l| l.trim_start().starts_with("grpc: {"))
        .flat_map(|l| values_of(l, "port"))
        .collect();
    assert_eq!(probe_ports.len(), 3, "liveness, readiness, startup: {text}");
    assert!(probe_ports.iter().all(|p| *p == grpc.to_string()));
    // The Service forwards to the named container ports.
    let service_ports: Vec<(String, String)> = text
        .lines()
        .filter(|l| l.contains("targetPort"))
        .map(|l| {
            (
                values_of(l, "port")[0].clone(),
                values_of(l, "targetPort")[0].clone(),
            )
        })
        .collect();
    assert_eq!(
        service_ports,
        vec![
            (grpc.to_string(), "grpc".to_string()),
            (http.to_string(), "http".to_string())
        ]
    );
}

#[test]
fn compose_and_dockerfile_publish_the_same_ports() {
    let (grpc, http) = ports();
    let compose = read("deploy/compose.yaml");
    let wanted = format!("ports: [\"{grpc}:{grpc}\", \"{http}:{http}\"]");
    assert!(compose.contains(&wanted), "compose.yaml lacks {wanted}");
    assert!(compose.contains("./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml"));
    let docker = read("Dockerfile");
    assert!(docker.contains(&format!("EXPOSE {grpc} {http}")));
    assert!(docker.contains(&format!("http://127.0.0.1:{http}/healthz")));
}

#[test]
fn the_key_reader_finds_flow_map_values() {
    assert_eq!(
        values_of("- { name: http, containerPort: 8080 }", "containerPort"),
        vec!["8080"]
    );
    assert_eq!(
        values_of("  metrics_path: /metrics # c", "metrics_path"),
        vec!["/metrics"]
    );
    assert!(values_of("xport: 1", "port").is_empty());
}
