//! The library's tests (tests/Cargo.toml) are a package one level below the
//! repository's root, so `env!("CARGO_MANIFEST_DIR")` there is `tests/`,
//! not the root: a path built on it alone names a file that is not there,
//! or writes one where no one looks. This check finds such a use in the
//! package's areas.

use std::path::{Path, PathBuf};

use crate::no_unit_tests_in_src::rust_files;

/// The one form that names the root from the tests package.
const ROOT: &str = r#"concat!(env!("CARGO_MANIFEST_DIR"), "/..")"#;
const MANIFEST_DIR: &str = r#"env!("CARGO_MANIFEST_DIR")"#;

/// `line:column` of each use of the manifest directory not in [`ROOT`].
fn bare_uses(src: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (n, line) in src.lines().enumerate() {
        let mut from = 0;
        while let Some(i) = line[from..].find(MANIFEST_DIR) {
            let at = from + i;
            let in_root = at >= "concat!(".len() && line[at - "concat!(".len()..].starts_with(ROOT);
            if !in_root {
                out.push(format!("{}:{}", n + 1, at + 1));
            }
            from = at + MANIFEST_DIR.len();
        }
    }
    out
}

/// The areas of the tests package: the directories of its `[[test]]` paths.
fn areas(root: &Path) -> Vec<PathBuf> {
    let manifest = std::fs::read_to_string(root.join("tests/Cargo.toml")).unwrap();
    manifest
        .lines()
        .filter_map(|l| l.trim().strip_prefix("path = \""))
        .filter_map(|p| p.split('/').next())
        .map(|area| root.join("tests").join(area))
        .collect()
}

#[test]
fn the_library_tests_name_the_repository_root_not_their_package() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let areas = areas(root);
    assert!(areas.len() >= 7, "tests/Cargo.toml lists {areas:?}");
    let mut files = Vec::new();
    for area in &areas {
        rust_files(area, &mut files);
    }
    let found: Vec<String> = files
        .iter()
        .flat_map(|f| {
            let src = std::fs::read_to_string(f).unwrap();
            let rel = f.strip_prefix(root).unwrap().display().to_string();
            bare_uses(&src)
                .into_iter()
                .map(move |at| format!("{rel}:{at}"))
        })
        .collect();
    assert!(
        found.is_empty(),
        "CARGO_MANIFEST_DIR is tests/ in the tests package; write {ROOT}: {found:?}"
    );
}

#[test]
fn a_bare_manifest_dir_is_found_and_the_root_form_is_not() {
    let src = concat!(
        "let a = Path::new(env!(\"CARGO_MANIFEST_DIR\")).join(\"data\");\n",
        "let b = Path::new(concat!(env!(\"CARGO_MANIFEST_DIR\"), \"/..\"));\n",
    );
    assert_eq!(bare_uses(src), vec!["1:19".to_string()]);
}
