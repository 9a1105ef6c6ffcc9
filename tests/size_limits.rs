//! Size limits of the code in `src/`, checked: no source file longer than
//! [`MAX_FILE_LINES`] and no function longer than [`MAX_FN_LINES`], tests
//! apart (`tests.rs`, `*_tests.rs` and everything after `#[cfg(test)]`).
//! A long function is split into named steps; a long file by concern.

mod common;

use std::path::Path;

const MAX_FILE_LINES: usize = 500;
const MAX_FN_LINES: usize = 85;

/// The lines before any `#[cfg(test)]`.
fn code_lines(text: &str) -> Vec<&str> {
    text.lines().take_while(|l| l.trim() != "#[cfg(test)]").collect()
}

/// Whether a line starts a function with a body (not a signature in a trait).
fn fn_name(line: &str) -> Option<&str> {
    let mut rest = line.trim_start();
    for prefix in ["pub(crate) ", "pub(super) ", "pub ", "const ", "async ", "unsafe "] {
        rest = rest.strip_prefix(prefix).unwrap_or(rest);
    }
    let rest = rest.strip_prefix("async ").unwrap_or(rest);
    let name = rest.strip_prefix("fn ")?;
    let end = name.find(|c: char| !(c.is_alphanumeric() || c == '_'))?;
    (!line.trim_end().ends_with(';')).then_some(&name[..end])
}

/// Each function's (name, first line, length in lines): from its `fn` line
/// to the `}` at the same indentation.
fn functions<'a>(lines: &[&'a str]) -> Vec<(&'a str, usize, usize)> {
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let Some(name) = fn_name(line) else { continue };
        let indent = line.len() - line.trim_start().len();
        let end = lines[i..]
            .iter()
            .position(|l| {
                let at = l.len() - l.trim_start().len();
                at == indent && l.trim_start().starts_with('}')
            })
            .map_or(lines.len(), |k| i + k);
        out.push((name, i + 1, end - i + 1));
    }
    out
}

fn is_test_file(path: &Path) -> bool {
    path.file_name().is_some_and(|n| {
        let n = n.to_string_lossy();
        n == "tests.rs" || n.ends_with("_tests.rs")
    })
}

#[test]
fn no_source_file_or_function_is_too_long() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let files = common::rust_files(&root);
    let mut too_long = Vec::new();
    for path in files.iter().filter(|p| !is_test_file(p)) {
        let text = std::fs::read_to_string(path).expect("a readable source file");
        let lines = code_lines(&text);
        let rel = path.strip_prefix(&root).unwrap_or(path).display().to_string();
        if lines.len() > MAX_FILE_LINES {
            too_long.push(format!("{rel}: {} lines (at most {MAX_FILE_LINES})", lines.len()));
        }
        for (name, at, n) in functions(&lines) {
            if n > MAX_FN_LINES {
                too_long.push(format!("{rel}:{at} fn {name}: {n} lines (at most {MAX_FN_LINES})"));
            }
        }
    }
    assert!(too_long.is_empty(), "split these into named parts:\n{}", too_long.join("\n"));
}

#[test]
fn the_counter_measures_a_function_it_is_shown() {
    let text = "impl X {\n    pub async fn a(&self) {\n        one();\n        two();\n    }\n\n    fn b(&self) -> u8;\n}\n\nfn c() {\n}\n#[cfg(test)]\nfn hidden() {\n    x();\n}\n";
    let lines = code_lines(text);
    assert_eq!(functions(&lines), vec![("a", 2, 4), ("c", 10, 2)]);
    assert_eq!(lines.len(), 11, "the code ends at #[cfg(test)]");
}
