//! The unit tests of `puma_mpc::plot::animate`, moved out of
//! `src/plot/animate.rs` so that `cargo test` compiles the library once.

use puma_mpc::plot::animate::*;
use puma_mpc::plot::style::nice_step;
use puma_mpc::plot::style::PALETTE;

#[test]
fn the_palette_keeps_every_drawing_colour_exactly() {
    let (p, lut) = palette();
    assert!(p.len() <= TRANSPARENT as usize);
    let mut colours = vec![
        BACKGROUND,
        JOINT_MARKER,
        LINK,
        PEDESTAL,
        GHOST,
        MARKER_RING,
        GRID,
        CURSOR,
    ];
    colours.extend(PALETTE.iter().map(|c| [c.0, c.1, c.2]));
    colours.extend((1..=TRAIL_LEVELS).map(trail_colour));
    for c in colours {
        let i = lut[lut_index(&c)];
        assert_ne!(i, TRANSPARENT);
        assert_eq!(p[i as usize], c, "{c:?}");
    }
    // Any other colour maps to a near entry.
    for c in [[1u8, 2, 3], [250, 10, 128], [90, 91, 92], [200, 150, 100]] {
        let e = p[lut[lut_index(&c)] as usize];
        let far = (0..3).map(|m| c[m].abs_diff(e[m])).max().unwrap();
        assert!(far <= 40, "{c:?} -> {e:?}");
    }
}

#[test]
fn grid_steps_are_round() {
    assert_eq!(nice_step(0.3), 0.2);
    assert_eq!(nice_step(0.04), 0.05);
    assert_eq!(nice_step(1.2), 1.0);
    assert_eq!(nice_step(8.0), 10.0);
}

#[test]
fn sizes_and_views_parse_and_the_rest_is_refused() {
    assert_eq!(parse_size("640x480"), Ok([640, 480]));
    assert_eq!(parse_view("-60, 25"), Ok([-60.0, 25.0]));
    assert!(parse_size("640").is_err());
    assert!(parse_size("x480").is_err());
    assert!(parse_view("1,2,3").is_err());
    assert!(parse_view("1,NaN").is_err());
}
