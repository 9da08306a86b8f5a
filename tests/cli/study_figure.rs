//! Issue 19's acceptance check of the mismatch study's figure: it names its
//! model cases on a categorical axis (in the SVG, where text stays text).

use std::process::Command;

#[test]
fn the_mismatch_figure_names_its_model_cases() {
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .args(["study", "mismatch", "--out"])
        .arg(tmp.path())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = tmp.path().join("mismatch");
    assert!(dir.join("mismatch.png").is_file());
    let svg = std::fs::read_to_string(dir.join("mismatch.svg")).unwrap();
    // Each <text> element's content (plotters writes it on its own line).
    let texts: Vec<&str> = svg
        .split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim())
        })
        .collect();
    for name in [
        "matched",
        "masses, inertias ×0.8",
        "masses, inertias ×1.2",
        "friction not modelled",
    ] {
        assert!(
            texts.contains(&name),
            "mismatch.svg lacks the group label {name}: {texts:?}"
        );
    }
    // The categories are no longer numbers on a line: no "model case" axis,
    // and the names are not only in the title.
    assert!(!svg.contains("model case"));
    assert!(!svg.contains("0: matched"));
    // The payload crossings are marked and explained.
    assert!(
        texts.iter().any(|t| t.starts_with("MPC below PD from")),
        "crossing not labelled"
    );
}
