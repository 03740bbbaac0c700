//! Where a key path (`people[2].stature_m`) sits in a scenario file, so every error can name a line and column.

use toml_edit::{ImDocument, Item, Value};

/// One step of a key path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Segment {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
}

/// A key path into a TOML document, printed as `sensors[0].rate_hz`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct KeyPath(pub Vec<Segment>);

impl KeyPath {
    /// Parses `a.b[2].c` or `a.b.2.c`.
    pub fn parse(text: &str) -> Option<KeyPath> {
        let mut segments = Vec::new();
        for part in text.split('.') {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            if name.is_empty() && segments.is_empty() {
                return None;
            }
            if !name.is_empty() {
                match name.parse::<usize>() {
                    Ok(i) if !segments.is_empty() => segments.push(Segment::Index(i)),
                    _ => segments.push(Segment::Key(name.to_string())),
                }
            }
            while let Some(stripped) = rest.strip_prefix('[') {
                let end = stripped.find(']')?;
                segments.push(Segment::Index(stripped[..end].parse().ok()?));
                rest = &stripped[end + 1..];
            }
            if !rest.is_empty() {
                return None;
            }
        }
        (!segments.is_empty()).then_some(KeyPath(segments))
    }

    /// This path with `key` appended.
    pub fn key(&self, key: &str) -> KeyPath {
        let mut p = self.clone();
        p.0.push(Segment::Key(key.to_string()));
        p
    }

    /// This path with `index` appended.
    pub fn index(&self, index: usize) -> KeyPath {
        let mut p = self.clone();
        p.0.push(Segment::Index(index));
        p
    }

    /// Whether `self` starts with `prefix`.
    pub fn starts_with(&self, prefix: &KeyPath) -> bool {
        self.0.len() >= prefix.0.len() && self.0[..prefix.0.len()] == prefix.0[..]
    }
}

impl std::fmt::Display for KeyPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Segment::Key(k) if i == 0 => write!(f, "{k}")?,
                Segment::Key(k) => write!(f, ".{k}")?,
                Segment::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

/// Line and column (both from 1) of byte `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// A place in the document while walking a path.
#[derive(Clone, Copy)]
enum Node<'a> {
    Table(&'a dyn toml_edit::TableLike),
    Value(&'a Value),
}

impl<'a> Node<'a> {
    fn of_item(item: &'a Item) -> Option<Node<'a>> {
        match item {
            Item::Value(v) => Some(Node::Value(v)),
            Item::Table(t) => Some(Node::Table(t)),
            Item::ArrayOfTables(_) | Item::None => None,
        }
    }
}

/// Byte range of the deepest part of `path` present in `doc`: the key itself where the TOML names it,
/// else its value, else the closest enclosing table or array element.
pub fn span_of(doc: &ImDocument<String>, path: &KeyPath) -> Option<std::ops::Range<usize>> {
    let mut best = None;
    let mut node = Some(Node::Table(doc.as_table()));
    // An array of tables is not a value; remember it until the index that follows.
    let mut tables: Option<&toml_edit::ArrayOfTables> = None;
    for segment in &path.0 {
        match (segment, node, tables) {
            (Segment::Index(i), _, Some(array)) => {
                let Some(t) = array.get(*i) else { return best };
                best = t.span().or(best);
                node = Some(Node::Table(t));
                tables = None;
            }
            (Segment::Key(k), Some(Node::Table(t)), None) => {
                let Some((key, item)) = t.get_key_value(k) else {
                    return best;
                };
                best = key.span().or_else(|| item.span()).or(best);
                if let Item::ArrayOfTables(a) = item {
                    tables = Some(a);
                    node = None;
                } else {
                    node = Node::of_item(item);
                }
            }
            (Segment::Key(k), Some(Node::Value(Value::InlineTable(t))), None) => {
                let Some((key, item)) = t.get_key_value(k) else {
                    return best;
                };
                best = key.span().or_else(|| item.span()).or(best);
                node = Node::of_item(item);
            }
            (Segment::Index(i), Some(Node::Value(Value::Array(a))), None) => {
                let Some(v) = a.get(*i) else { return best };
                best = v.span().or(best);
                node = Some(Node::Value(v));
            }
            _ => return best,
        }
    }
    best
}
