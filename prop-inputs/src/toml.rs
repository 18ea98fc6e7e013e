//! Generators of TOML documents of a given schema: the schema's tables and keys (sometimes an
//! unknown one, a dotted one, a table repeated as an array of tables) with values of every TOML
//! type, well-formed or not, so that a config parser sees its own keys with wrong types,
//! out-of-range numbers and malformed literals, not only syntax errors.

use proptest::prelude::*;

/// Pieces of TOML syntax, for [`crate::mutated_text`] and [`crate::any_text`].
pub const TOKENS: &[&str] = &[
    "\n",
    "=",
    " = ",
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    ",",
    ".",
    "\"",
    "'",
    "\"\"\"",
    "'''",
    "#",
    "\\",
    "\\u0000",
    "\\uD800",
    "nan",
    "inf",
    "-inf",
    "1e400",
    "-0",
    "0x",
    "_",
    "true",
    "1979-05-27T07:32:00Z",
    "4294967296",
    "18446744073709551616",
];

/// A TOML basic string holding `s`.
pub fn quoted(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// One TOML value, as written: every type (arrays and inline tables nested up to 3 deep),
/// `words` as strings, numbers near 0 and anywhere, the special floats, and a few malformed
/// numbers.
pub fn value(words: &'static [&'static str]) -> impl Strategy<Value = String> {
    let words = prop::sample::select(words.to_vec()).prop_map(quoted);
    let integer = prop_oneof![
        2 => any::<i64>().prop_map(|i| i.to_string()),
        6 => (-30i64..120).prop_map(|i| i.to_string()),
        1 => prop::sample::select(vec![
            "0x7f",
            "0o17",
            "0b101",
            "1_000",
            "+1",
            "-0",
            "9223372036854775808",
            "-9223372036854775809",
            "01",
        ])
        .prop_map(str::to_owned),
    ];
    let float = prop_oneof![
        2 => any::<f64>()
            .prop_filter("TOML writes nan and inf in lower case", |x| x.is_finite())
            .prop_map(|x| format!("{x:?}")),
        6 => (-100.0..1000.0f64).prop_map(|x| format!("{x:?}")),
        1 => prop::sample::select(vec!["nan", "-nan", "inf", "-inf"]).prop_map(str::to_owned),
        1 => prop::sample::select(vec![
            "+nan", "+inf", "1e400", "-1e400", "1e-400", "0.0", "-0.0", "3.", ".5", "1e",
            "6.02e+23", "1.7976931348623157e308",
        ])
        .prop_map(str::to_owned),
    ];
    let leaf = prop_oneof![
        6 => words,
        2 => any::<String>().prop_map(|s| quoted(&s)),
        1 => "'[ -&(-~]{0,12}'",
        4 => integer,
        4 => float,
        1 => any::<bool>().prop_map(|b| b.to_string()),
        1 => Just("1979-05-27T07:32:00Z".to_owned()),
    ];
    leaf.prop_recursive(3, 24, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(|v| format!("[{}]", v.join(", "))),
            prop::collection::vec(("[a-z_]{1,8}", inner), 0..4).prop_map(|kv| {
                let kv: Vec<String> = kv.into_iter().map(|(k, v)| format!("{k} = {v}")).collect();
                format!("{{{}}}", kv.join(", "))
            }),
        ]
    })
}

/// A document of `tables` (name, keys; `""` is the top level): each table at most once
/// (sometimes as an array of tables), up to 4 of its keys (sometimes an unknown key, or in a
/// table a dotted key naming a subtable the schema does not have), each with a [`value`].
pub fn document(
    tables: &'static [(&'static str, &'static [&'static str])],
    words: &'static [&'static str],
) -> impl Strategy<Value = String> {
    let key = move |keys: &'static [&'static str], top: bool| {
        prop_oneof![
            8 => prop::sample::select(keys.to_vec()).prop_map(str::to_owned),
            1 => "[a-z_]{1,12}",
            if top { 0 } else { 1 } => Just("sub.key".to_owned()),
        ]
    };
    let tables: Vec<_> = tables
        .iter()
        .map(move |&(name, keys)| {
            prop::option::weighted(
                0.6,
                (
                    prop_oneof![8 => Just(false), 1 => Just(true)],
                    prop::collection::btree_map(key(keys, name.is_empty()), value(words), 0..5),
                ),
            )
            .prop_map(move |t| (name, t))
        })
        .collect();
    tables.prop_map(|tables| {
        let mut out = String::new();
        // `tables` puts the top level first: after a header its keys would belong to that table.
        for (name, table) in tables {
            let Some((array, pairs)) = table else {
                continue;
            };
            if !name.is_empty() {
                out.push_str(&if array {
                    format!("[[{name}]]\n")
                } else {
                    format!("[{name}]\n")
                });
            }
            for (k, v) in pairs {
                out.push_str(&format!("{k} = {v}\n"));
            }
        }
        out
    })
}

/// The assignment lines of `text` (`key = value`, also commented out as `# key = value`):
/// line number, whether commented out, the text before the value, and the comment after it.
fn assignments(text: &str) -> Vec<(usize, bool, String, String)> {
    text.lines()
        .enumerate()
        .filter_map(|(i, line)| {
            let (commented, body) = match line.strip_prefix("# ") {
                Some(rest) => (true, rest),
                None => (false, line),
            };
            let (key, rest) = body.split_once('=')?;
            let key = key.trim();
            if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return None;
            }
            let comment = rest.find(" #").map_or("", |at| &rest[at..]);
            Some((i, commented, format!("{key} = "), comment.to_owned()))
        })
        .collect()
}

/// `text` (a config file) with one to three of its values replaced by a [`value`], and
/// sometimes every commented-out key and table header put back in: the file's own keys, in
/// their own tables, with values of any type.
pub fn with_values_replaced(
    text: &'static str,
    words: &'static [&'static str],
) -> impl Strategy<Value = String> {
    let lines = assignments(text);
    (
        prop::collection::vec((any::<prop::sample::Index>(), value(words)), 1..=3),
        any::<bool>(),
    )
        .prop_map(move |(replace, uncomment)| {
            let mut out: Vec<String> = text.lines().map(str::to_owned).collect();
            if uncomment {
                for line in &mut out {
                    if let Some(rest) = line.strip_prefix("# ")
                        && (rest.starts_with('[') || rest.contains(" = "))
                    {
                        *line = rest.to_owned();
                    }
                }
            }
            if !lines.is_empty() {
                for (at, v) in replace {
                    let (i, commented, key, comment) = &lines[at.index(lines.len())];
                    let hash = if *commented && !uncomment { "# " } else { "" };
                    out[*i] = format!("{hash}{key}{v}{comment}");
                }
            }
            out.join("\n") + "\n"
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignments_are_found_commented_or_not() {
        let text = "[a]\nx = 1 # one\n# y = [2]\n# a comment\nz=3\n";
        let found = assignments(text);
        let keys: Vec<_> = found.iter().map(|a| (a.0, a.1, a.2.as_str())).collect();
        assert_eq!(
            keys,
            [(1, false, "x = "), (2, true, "y = "), (4, false, "z = ")]
        );
        assert_eq!(found[0].3, " # one");
    }
}
