//! A URDF edited between two loads in one process is loaded anew, and the
//! first file's recorded SHA-256 refuses the edit (issue 29: the cache of
//! loaded arms was keyed on the `[robot]` table, which holds the path
//! string, so the second load returned the first file's arm and hash).

use puma_mpc::config::robot::load;
use puma_mpc::config::{sha256_hex, RobotConfig};
use puma_mpc::robot::Arm;

#[test]
fn a_urdf_edited_between_two_loads_is_loaded_anew() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arm.urdf");
    let original = std::fs::read_to_string(concat!(
        concat!(env!("CARGO_MANIFEST_DIR"), "/.."),
        "/data/robots/ur5.urdf"
    ))
    .unwrap();
    std::fs::write(&path, &original).unwrap();
    let rc = RobotConfig {
        urdf: Some(path.display().to_string()),
        ..RobotConfig::default()
    };
    let (first, first_hash) = load(&rc, "c.toml").unwrap();
    // The UR5's last link weighs 0.1879 kg: make it 1.5 kg.
    let edited = original.replacen(r#"<mass value="0.1879"/>"#, r#"<mass value="1.5"/>"#, 1);
    assert_ne!(edited, original, "the edit applies");
    std::fs::write(&path, &edited).unwrap();
    let (second, second_hash) = load(&rc, "c.toml").unwrap();
    assert_eq!(second_hash, sha256_hex(edited.as_bytes()));
    assert_ne!(first_hash, second_hash);
    let last = |a: &Arm| a.chain().joints.last().unwrap().mass;
    // Exact up to the rounding of one sum of masses.
    assert!(
        (last(&second) - last(&first) - (1.5 - 0.1879)).abs() < 1e-12,
        "{} then {}",
        last(&first),
        last(&second)
    );
    // The first file's hash now refuses the edited file, in one line.
    let pinned = RobotConfig {
        urdf_sha256: Some(first_hash.clone()),
        ..rc.clone()
    };
    let e = load(&pinned, "c.toml")
        .expect_err("the file changed")
        .to_string();
    assert!(
        e.contains("robot.urdf_sha256") && e.contains("changed") && !e.contains('\n'),
        "{e}"
    );
    // Back to the original bytes: its hash and its arm again.
    std::fs::write(&path, &original).unwrap();
    let (again, hash) = load(&pinned, "c.toml").unwrap();
    assert_eq!(hash, first_hash);
    assert_eq!(last(&again), last(&first));
}
