//! Issue 19's acceptance checks of the plotting style: the tick generator
//! of log axes, and the mismatch study's figure naming its model cases on
//! a categorical axis (in the SVG, where text stays text).

use std::process::Command;

use puma_mpc::plot::style::log_ticks;

fn main_ticks_are(lo: f64, hi: f64, want: &[f64]) {
    let t = log_ticks(lo, hi);
    assert_eq!(t.major.len(), want.len(), "[{lo}, {hi}]: {:?}", t.major);
    for (got, want) in t.major.iter().zip(want) {
        // Powers of ten computed as 10^k: equal to the literal within
        // one rounding of the last bit.
        assert!((got - want).abs() <= 1e-15 * want, "{got} vs {want}");
    }
}

#[test]
fn a_log_axis_over_9e_4_to_0_2_has_major_ticks_at_1e_3_1e_2_1e_1_only() {
    main_ticks_are(9e-4, 0.2, &[1e-3, 1e-2, 1e-1]);
    let t = log_ticks(9e-4, 0.2);
    // Minor ticks between them, none at a decade.
    assert!(t.minor.contains(&0.2) && t.minor.iter().any(|v| (v - 2e-3).abs() < 1e-18));
    for v in &t.minor {
        let e = v.log10();
        assert!((e - e.round()).abs() > 1e-6, "minor tick {v} on a decade");
    }
    // A range starting on a decade includes it; one inside a decade has
    // none.
    main_ticks_are(1e-3, 0.02, &[1e-3, 1e-2]);
    main_ticks_are(2.0, 9.0, &[]);
}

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
