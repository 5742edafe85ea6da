//! The deploy files' YAML, parsed by `serde_yaml_ng`, with accessors that refuse to guess: a
//! missing key panics naming its path, and a node of another kind than asked for (a number
//! where a string is wanted, a map where a list is) panics showing the node. The parser itself
//! rejects duplicate keys and more than one document where one is expected.

use serde::Deserialize;
pub use serde_yaml_ng::Value as Yaml;

/// Every document of a multi-document YAML text.
pub fn yaml_docs(text: &str) -> Vec<Yaml> {
    serde_yaml_ng::Deserializer::from_str(text)
        .map(|doc| Yaml::deserialize(doc).unwrap_or_else(|e| panic!("bad YAML: {e}")))
        .collect()
}

/// The one document of a YAML text; panics if there are more.
pub fn yaml_doc(text: &str) -> Yaml {
    serde_yaml_ng::from_str(text).unwrap_or_else(|e| panic!("bad YAML: {e}"))
}

/// Strict reads of a [`Yaml`] node.
pub trait Node {
    /// The node at a `.`-separated path of map keys; panics naming the path.
    fn at(&self, path: &str) -> &Yaml;
    /// The string; panics on any other node, numbers included.
    fn str(&self) -> &str;
    /// A string or a number, as text (Kubernetes quantities may be either).
    fn scalar(&self) -> String;
    /// An integer from 1 to 65535.
    fn port(&self) -> u16;
    /// The list's items; panics on anything else.
    fn seq(&self) -> &[Yaml];
    /// The map's entries, whose keys must be strings; panics on anything else.
    fn entries(&self) -> Vec<(String, &Yaml)>;
    /// A list of strings; panics otherwise.
    fn strings(&self) -> Vec<String>;
}

impl Node for Yaml {
    fn at(&self, path: &str) -> &Yaml {
        path.split('.').fold(self, |node, key| {
            node.get(key).unwrap_or_else(|| panic!("no `{path}` (stuck at `{key}`) in {node:?}"))
        })
    }

    fn str(&self) -> &str {
        self.as_str().unwrap_or_else(|| panic!("expected a string, found {self:?}"))
    }

    fn scalar(&self) -> String {
        match self {
            Yaml::String(s) => s.clone(),
            Yaml::Number(n) => n.to_string(),
            other => panic!("expected a string or a number, found {other:?}"),
        }
    }

    fn port(&self) -> u16 {
        self.as_u64()
            .and_then(|p| u16::try_from(p).ok())
            .filter(|p| *p > 0)
            .unwrap_or_else(|| panic!("expected a port number, found {self:?}"))
    }

    fn seq(&self) -> &[Yaml] {
        self.as_sequence().unwrap_or_else(|| panic!("expected a list, found {self:?}"))
    }

    fn entries(&self) -> Vec<(String, &Yaml)> {
        let map = self.as_mapping().unwrap_or_else(|| panic!("expected a map, found {self:?}"));
        map.iter().map(|(k, v)| (k.str().to_string(), v)).collect()
    }

    fn strings(&self) -> Vec<String> {
        self.seq().iter().map(|s| s.str().to_string()).collect()
    }
}
