//! Finds the line of a dotted key in a scene's TOML text, for messages about values that
//! parsed but cannot run. Handles `[table]` and `[[array]]` headers, `key = value` lines and
//! indexed paths such as `beads.list[3].diameter`; falls back to the table header.

/// 1-based line of `path` in `text`, if it can be found.
pub fn line_of(text: &str, path: &str) -> Option<usize> {
    // Split off an array-of-tables index: "beads.list[3].diameter" -> ("beads.list", 3, "diameter").
    let (table_path, index, rest) = match path.find('[') {
        Some(open) => {
            let close = path[open..].find(']')? + open;
            let idx: usize = path[open + 1..close].parse().ok()?;
            let rest = path[close + 1..].trim_start_matches('.');
            (&path[..open], Some(idx), rest)
        }
        None => (path, None, ""),
    };
    let mut header = String::new();
    let mut seen = 0usize;
    let mut header_line = None;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if let Some(h) = line.strip_prefix("[[").and_then(|l| l.strip_suffix("]]")) {
            header = h.trim().to_string();
            if index.is_some() && header == table_path {
                if Some(seen) == index {
                    header_line = Some(n + 1);
                }
                seen += 1;
            }
            continue;
        }
        if let Some(h) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            header = h.trim().to_string();
            if index.is_none() && header == path {
                return Some(n + 1);
            }
            continue;
        }
        let Some((key, _)) = line.split_once('=') else {
            continue;
        };
        let key = key.trim().trim_matches('"');
        let full = if header.is_empty() {
            key.to_string()
        } else {
            format!("{header}.{key}")
        };
        match index {
            None if full == path => return Some(n + 1),
            Some(i) if header == table_path && seen == i + 1 && !rest.is_empty() && key == rest => {
                return Some(n + 1)
            }
            _ => {}
        }
    }
    if header_line.is_some() {
        return header_line;
    }
    // A key inside an inline table or a dotted key: the line of its parent.
    let parent = path.rsplit_once('.').map(|p| p.0)?;
    line_of(text, parent)
}

/// Dotted key assigned on 1-based `line` of `text` (the inverse of [`line_of`]), if that line
/// is a `key = value` line.
pub fn key_of_line(text: &str, line: usize) -> Option<String> {
    let mut header = String::new();
    for (n, raw) in text.lines().enumerate() {
        let l = raw.split('#').next().unwrap_or("").trim();
        if let Some(h) = l.strip_prefix("[[").and_then(|l| l.strip_suffix("]]")) {
            header = h.trim().to_string();
        } else if let Some(h) = l.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            header = h.trim().to_string();
        } else if n + 1 == line {
            let (key, _) = l.split_once('=')?;
            let key = key.trim().trim_matches('"');
            return Some(if header.is_empty() {
                key.to_string()
            } else {
                format!("{header}.{key}")
            });
        }
        if n + 1 == line {
            return None;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::line_of;

    #[test]
    fn finds_keys_tables_and_array_entries() {
        let t = "name = \"x\"\n[run]\nduration = 1\n[effects.lubrication]\nviscosity = 1\n\
                 [[beads.list]]\ndiameter = 1\n[[beads.list]]\nposition = [0,0,0]\ndiameter = 2\n";
        assert_eq!(line_of(t, "name"), Some(1));
        assert_eq!(line_of(t, "run.duration"), Some(3));
        assert_eq!(line_of(t, "effects.lubrication.viscosity"), Some(5));
        assert_eq!(line_of(t, "effects.lubrication"), Some(4));
        assert_eq!(line_of(t, "beads.list[1].diameter"), Some(10));
        assert_eq!(line_of(t, "beads.list[0].diameter"), Some(7));
        assert_eq!(line_of(t, "run.missing"), Some(2));
        assert_eq!(
            super::key_of_line(t, 5).as_deref(),
            Some("effects.lubrication.viscosity")
        );
        assert_eq!(
            super::key_of_line(t, 10).as_deref(),
            Some("beads.list.diameter")
        );
        assert_eq!(super::key_of_line(t, 4), None);
    }
}
