//! A strict parser of the Prometheus text exposition format (0.0.4) and a `/metrics` scraper.
//!
//! Strict means every line must be a `# HELP`, `# TYPE`, another comment, blank, or a sample
//! `name{label="value",...} number`, every sample's family must have been declared by a
//! `# TYPE` line before it, and histogram buckets must be cumulative with a `+Inf` bucket
//! equal to `_count`.

use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

/// One sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The sample name (with `_total`, `_bucket`, ... suffixes).
    pub name: String,
    /// Label pairs in order.
    pub labels: Vec<(String, String)>,
    /// The value.
    pub value: f64,
}

/// A parsed exposition.
#[derive(Debug, Clone, Default)]
pub struct Metrics {
    /// Family name → type.
    pub types: HashMap<String, String>,
    /// Every sample in order.
    pub samples: Vec<Sample>,
}

impl Metrics {
    /// The value of the sample `name` whose labels include all of `labels`.
    pub fn value(&self, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
        self.samples
            .iter()
            .find(|s| {
                s.name == name
                    && labels.iter().all(|(k, v)| s.labels.iter().any(|(a, b)| a == k && b == v))
            })
            .map(|s| s.value)
    }
}

fn valid_name(n: &str) -> bool {
    let mut chars = n.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_' || c == ':')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
}

fn parse_value(v: &str) -> Option<f64> {
    match v {
        "+Inf" => Some(f64::INFINITY),
        "-Inf" => Some(f64::NEG_INFINITY),
        "NaN" => Some(f64::NAN),
        _ => v.parse().ok(),
    }
}

fn family_of<'a>(name: &'a str, types: &HashMap<String, String>) -> Option<&'a str> {
    if types.contains_key(name) {
        return Some(name);
    }
    for suffix in ["_total", "_bucket", "_sum", "_count", "_created"] {
        if let Some(base) = name.strip_suffix(suffix)
            && types.contains_key(base)
        {
            return Some(base);
        }
    }
    None
}

/// Parses `text`, or says which line is wrong.
pub fn parse(text: &str) -> Result<Metrics, String> {
    let mut m = Metrics::default();
    for (i, line) in text.lines().enumerate() {
        let err = |why: &str| format!("line {}: {why}: {line:?}", i + 1);
        if line.trim().is_empty() || line == "# EOF" {
            continue;
        }
        if let Some(rest) = line.strip_prefix("# TYPE ") {
            let mut parts = rest.split_whitespace();
            let (Some(name), Some(kind), None) = (parts.next(), parts.next(), parts.next()) else {
                return Err(err("malformed TYPE"));
            };
            if !valid_name(name)
                || ![
                    "counter",
                    "gauge",
                    "histogram",
                    "summary",
                    "untyped",
                    "info",
                    "stateset",
                    "unknown",
                ]
                .contains(&kind)
            {
                return Err(err("bad TYPE"));
            }
            m.types.insert(name.to_string(), kind.to_string());
            continue;
        }
        if line.starts_with('#') {
            continue;
        }
        let (head, value) = line.rsplit_once(' ').ok_or_else(|| err("no value"))?;
        let value = parse_value(value).ok_or_else(|| err("bad value"))?;
        let (name, labels) = match head.split_once('{') {
            Some((name, rest)) => {
                let body = rest.strip_suffix('}').ok_or_else(|| err("unclosed labels"))?;
                let mut labels = Vec::new();
                for pair in body.split(',').filter(|p| !p.is_empty()) {
                    let (k, v) = pair.split_once('=').ok_or_else(|| err("bad label"))?;
                    let v = v
                        .strip_prefix('"')
                        .and_then(|v| v.strip_suffix('"'))
                        .ok_or_else(|| err("unquoted label value"))?;
                    if !valid_name(k) {
                        return Err(err("bad label name"));
                    }
                    labels.push((k.to_string(), v.to_string()));
                }
                (name, labels)
            }
            None => (head, Vec::new()),
        };
        if !valid_name(name) {
            return Err(err("bad metric name"));
        }
        if family_of(name, &m.types).is_none() {
            return Err(err("sample before its TYPE"));
        }
        m.samples.push(Sample { name: name.to_string(), labels, value });
    }
    check_histograms(&m)?;
    Ok(m)
}

fn check_histograms(m: &Metrics) -> Result<(), String> {
    for (family, kind) in &m.types {
        if kind != "histogram" {
            continue;
        }
        let buckets: Vec<&Sample> =
            m.samples.iter().filter(|s| s.name == format!("{family}_bucket")).collect();
        let mut last = 0.0;
        for b in &buckets {
            if b.value < last {
                return Err(format!("{family}: buckets are not cumulative"));
            }
            last = b.value;
        }
        let inf = buckets.iter().find(|b| b.labels.iter().any(|(k, v)| k == "le" && v == "+Inf"));
        let count = m.value(&format!("{family}_count"), &[]);
        match (inf, count) {
            (Some(i), Some(c)) if i.value == c => {}
            _ => return Err(format!("{family}: the +Inf bucket must exist and equal _count")),
        }
    }
    Ok(())
}

/// `GET /metrics` from `addr` (host:port); the body.
pub fn scrape(addr: &str) -> std::io::Result<String> {
    let mut s = TcpStream::connect(addr)?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")?;
    let mut response = String::new();
    s.read_to_string(&mut response)?;
    let (head, body) = response.split_once("\r\n\r\n").unwrap_or((&response, ""));
    if !head.starts_with("HTTP/1.1 200") {
        return Err(std::io::Error::other(format!("bad status: {head}")));
    }
    Ok(body.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parser_rejects_malformed_text() {
        assert!(parse("# TYPE a counter\na_total 1\n").is_ok());
        assert!(parse("a_total 1\n").is_err(), "sample before TYPE");
        assert!(parse("# TYPE a counter\na_total one\n").is_err(), "bad value");
        assert!(parse("# TYPE a gauge\na{x=1} 1\n").is_err(), "unquoted label");
        let hist = "# TYPE h histogram\nh_bucket{le=\"1\"} 2\nh_bucket{le=\"+Inf\"} 1\nh_sum 1\nh_count 1\n";
        assert!(parse(hist).is_err(), "non-cumulative buckets");
    }
}
