//! A reader for the YAML subset the deploy files are written in: block maps and lists,
//! one-line `[..]` lists, quoted and plain scalars, comments. It panics on anything else, so a
//! deploy file that leaves the subset fails its test loudly instead of being misread.

/// A YAML node of the subset the deploy files use.
#[derive(Debug, Clone, PartialEq)]
pub enum Yaml {
    /// A block or `{}` map, in file order.
    Map(Vec<(String, Yaml)>),
    /// A block or one-line `[..]` list.
    Seq(Vec<Yaml>),
    /// A scalar, unquoted.
    Str(String),
}

impl Yaml {
    /// The value of `key` in a map (`None` for a missing key or a non-map).
    pub fn get(&self, key: &str) -> Option<&Yaml> {
        match self {
            Yaml::Map(entries) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The node at a `.`-separated path of map keys; panics naming the path.
    pub fn at(&self, path: &str) -> &Yaml {
        path.split('.').fold(self, |node, key| {
            node.get(key).unwrap_or_else(|| panic!("no `{path}` (stuck at `{key}`) in {node:?}"))
        })
    }

    /// The scalar; panics on a map or list.
    pub fn str(&self) -> &str {
        match self {
            Yaml::Str(s) => s,
            other => panic!("expected a scalar, found {other:?}"),
        }
    }

    /// The list's items; panics on a map or scalar.
    pub fn seq(&self) -> &[Yaml] {
        match self {
            Yaml::Seq(items) => items,
            other => panic!("expected a list, found {other:?}"),
        }
    }

    /// The map's entries; panics on a list or scalar.
    pub fn entries(&self) -> &[(String, Yaml)] {
        match self {
            Yaml::Map(entries) => entries,
            other => panic!("expected a map, found {other:?}"),
        }
    }

    /// A list of scalars as strings; panics otherwise.
    pub fn strings(&self) -> Vec<String> {
        self.seq().iter().map(|s| s.str().to_string()).collect()
    }
}

/// Every document of a multi-document YAML text.
pub fn yaml_docs(text: &str) -> Vec<Yaml> {
    let mut docs = Vec::new();
    let mut lines: Vec<(usize, String)> = Vec::new();
    let mut flush = |lines: &mut Vec<(usize, String)>| {
        if !lines.is_empty() {
            let mut i = 0;
            let indent = lines[0].0;
            docs.push(parse_block(lines, &mut i, indent));
            assert_eq!(i, lines.len(), "trailing lines not parsed: {:?}", &lines[i..]);
            lines.clear();
        }
    };
    for raw in text.lines() {
        if raw.trim_end() == "---" {
            flush(&mut lines);
            continue;
        }
        let content = strip_comment(raw);
        if content.trim().is_empty() {
            continue;
        }
        assert!(!raw.contains('\t'), "tab in YAML line {raw:?}");
        let indent = content.len() - content.trim_start().len();
        lines.push((indent, content.trim().to_string()));
    }
    flush(&mut lines);
    docs
}

/// The one document of a YAML text; panics if there are more.
pub fn yaml_doc(text: &str) -> Yaml {
    let mut docs = yaml_docs(text);
    assert_eq!(docs.len(), 1, "expected one YAML document");
    docs.remove(0)
}

/// The line without a `#` comment (a `#` that starts the line or follows a space, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut quote = None;
    let mut prev = ' ';
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') if prev == ' ' => return &line[..i],
            _ => {}
        }
        prev = c;
    }
    line
}

fn is_seq_item(content: &str) -> bool {
    content == "-" || content.starts_with("- ")
}

/// `key: value` or `key:` split at the first `:` outside quotes that ends the line or is
/// followed by a space.
fn split_key(content: &str) -> Option<(String, &str)> {
    let mut quote = None;
    let bytes = content.as_bytes();
    for (i, c) in content.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') if i == 0 => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, ':') if i + 1 == bytes.len() || bytes[i + 1] == b' ' => {
                return Some((unquote(content[..i].trim()), content[i + 1..].trim()));
            }
            _ => {}
        }
    }
    None
}

/// A scalar without its quotes (`".."` with escapes, `'..'` with `''`).
pub fn unquote(s: &str) -> String {
    if s.len() >= 2 && s.starts_with('"') && s.ends_with('"') {
        let mut out = String::new();
        let mut chars = s[1..s.len() - 1].chars();
        while let Some(c) = chars.next() {
            if c == '\\' {
                match chars.next() {
                    Some('n') => out.push('\n'),
                    Some('t') => out.push('\t'),
                    Some(other) => out.push(other),
                    None => panic!("dangling escape in {s}"),
                }
            } else {
                out.push(c);
            }
        }
        out
    } else if s.len() >= 2 && s.starts_with('\'') && s.ends_with('\'') {
        s[1..s.len() - 1].replace("''", "'")
    } else {
        s.to_string()
    }
}

/// An inline value: a scalar, a one-line `[a, "b"]` list of scalars, or `{}`.
pub fn parse_inline(value: &str) -> Yaml {
    assert!(
        !matches!(value.chars().next(), Some('|' | '>' | '&' | '*' | '!')),
        "YAML feature outside the deploy files' subset: {value:?}"
    );
    if value == "{}" {
        return Yaml::Map(Vec::new());
    }
    if let Some(inner) = value.strip_prefix('[') {
        let inner =
            inner.strip_suffix(']').unwrap_or_else(|| panic!("unclosed flow list {value:?}"));
        let mut items = Vec::new();
        let mut current = String::new();
        let mut quote = None;
        for c in inner.chars() {
            match (quote, c) {
                (None, '"' | '\'') => {
                    quote = Some(c);
                    current.push(c);
                }
                (Some(q), c) if c == q => {
                    quote = None;
                    current.push(c);
                }
                (None, ',') => {
                    items.push(Yaml::Str(unquote(current.trim())));
                    current.clear();
                }
                (None, '[' | '{') => panic!("nested flow collection in {value:?}"),
                _ => current.push(c),
            }
        }
        if !current.trim().is_empty() {
            items.push(Yaml::Str(unquote(current.trim())));
        }
        return Yaml::Seq(items);
    }
    Yaml::Str(unquote(value))
}

/// The block starting at line `i`, whose lines are indented by exactly `indent`.
fn parse_block(lines: &mut [(usize, String)], i: &mut usize, indent: usize) -> Yaml {
    if is_seq_item(&lines[*i].1) {
        let mut items = Vec::new();
        while *i < lines.len() && lines[*i].0 == indent && is_seq_item(&lines[*i].1) {
            let rest = lines[*i].1[1..].trim_start().to_string();
            if rest.is_empty() {
                *i += 1;
                let child = lines[*i].0;
                assert!(child > indent, "empty list item at {:?}", lines[*i]);
                items.push(parse_block(lines, i, child));
            } else if split_key(&rest).is_some() && !rest.starts_with('[') {
                // `- key: value` opens a map whose keys sit two columns in.
                lines[*i] = (indent + 2, rest);
                items.push(parse_block(lines, i, indent + 2));
            } else {
                items.push(parse_inline(&rest));
                *i += 1;
            }
        }
        return Yaml::Seq(items);
    }
    let mut entries = Vec::new();
    while *i < lines.len() && lines[*i].0 == indent && !is_seq_item(&lines[*i].1) {
        let line = lines[*i].1.clone();
        let (key, value) = split_key(&line).unwrap_or_else(|| panic!("not `key: value`: {line:?}"));
        *i += 1;
        let node = if !value.is_empty() {
            parse_inline(value)
        } else if *i < lines.len() && lines[*i].0 > indent {
            let child = lines[*i].0;
            parse_block(lines, i, child)
        } else if *i < lines.len() && lines[*i].0 == indent && is_seq_item(&lines[*i].1) {
            parse_block(lines, i, indent)
        } else {
            Yaml::Str(String::new())
        };
        entries.push((key, node));
    }
    assert!(
        *i >= lines.len() || lines[*i].0 < indent,
        "bad indentation at {:?} (block indent {indent})",
        lines.get(*i)
    );
    Yaml::Map(entries)
}
