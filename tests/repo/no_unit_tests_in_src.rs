//! No test inside `src/`: the library is built without a test harness
//! (`[lib] test = false` in Cargo.toml, so that `cargo test` compiles the
//! crate once, not once more as its own unit-test binary), so a `#[test]`
//! or `#[cfg(test)]` written there would compile into nothing and never
//! run. The unit tests live in the area binaries, `tests/<area>/unit_*.rs`
//! (docs/getting-started.md). What comments and string literals say is
//! not code (doc examples are doc tests, which do run).

use std::path::{Path, PathBuf};

use super::module_graph::strip;

/// `file:line` of every test attribute in the code of `src` (comments and
/// literals blanked).
fn test_attributes(file: &str, src: &str) -> Vec<String> {
    strip(src)
        .lines()
        .enumerate()
        .filter(|(_, l)| {
            let l: String = l.chars().filter(|c| !c.is_whitespace()).collect();
            // `test` as a cfg predicate anywhere in a cfg: `cfg(test)`,
            // `cfg(all(test, unix))`, `cfg_attr(test, …)`.
            let cfg_test = l.contains("cfg")
                && ["(test)", "(test,", ",test)", ",test,"]
                    .iter()
                    .any(|p| l.contains(p));
            l.contains("#[test]") || cfg_test
        })
        .map(|(i, _)| format!("{file}:{}", i + 1))
        .collect()
}

pub(crate) fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn no_test_is_written_where_no_harness_runs_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    assert!(files.len() > 50, "src/ has {} .rs files", files.len());
    let found: Vec<String> = files
        .iter()
        .flat_map(|f| {
            let rel = f.strip_prefix(root).unwrap().display().to_string();
            test_attributes(&rel, &std::fs::read_to_string(f).unwrap())
        })
        .collect();
    assert!(
        found.is_empty(),
        "tests in src/, which no harness runs (move them to tests/<area>/unit_*.rs): {}",
        found.join(", ")
    );
}

#[test]
fn a_test_in_code_is_found_and_one_in_a_comment_or_string_is_not() {
    let src = "//! A module.\n\
               pub fn f() {}\n\
               // #[test] in a comment\n\
               /// ```\n/// #[test] fn doc() {}\n/// ```\n\
               const S: &str = \"#[cfg(test)]\";\n\
               #[cfg(test)]\n\
               mod tests {\n    #[ test ]\n    fn t() {}\n}\n\
               #[cfg(all(test, unix))]\nfn u() {}\n";
    assert_eq!(
        test_attributes("src/x.rs", src),
        ["src/x.rs:8", "src/x.rs:10", "src/x.rs:13"]
    );
}
