//! `gigavox render --shading scatter` as a user meets it: a lit, shadowed PNG; the light's options
//! change what it shows; bad values are one line naming the flag, exit code 2, nothing written.

mod common;

use common::{assert_user_error, gigavox_ok, scratch};

/// Renders the noise cloud small with `extra` flags; its RGBA8 pixels.
fn render(extra: &[&str]) -> image::RgbaImage {
    let dir = scratch("scatter");
    let args = [
        &[
            "render",
            "noise",
            "--levels",
            "4",
            "--brick",
            "8",
            "--size",
            "48x48",
            "--spp",
            "1",
            "--backend",
            "cpu",
            "-o",
            "s.png",
        ][..],
        extra,
    ]
    .concat();
    let out = gigavox_ok(&args, &dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("wrote s.png"), "{args:?}: {stderr}");
    let img = image::open(dir.join("s.png")).expect("a PNG").to_rgba8();
    assert_eq!(img.dimensions(), (48, 48));
    img
}

#[test]
fn scatter_writes_a_lit_png_that_its_options_change() {
    let lit = render(&["--shading", "scatter"]);
    assert!(lit.pixels().any(|p| p[3] > 0), "the cloud is visible");
    assert!(
        lit.pixels().any(|p| p[0] > 0 || p[1] > 0 || p[2] > 0),
        "and lit"
    );
    let phong = render(&[]);
    assert_ne!(lit, phong, "scatter is not phong");
    // Shadows off lets more light through; a coloured light from elsewhere tints the cloud.
    let unshadowed = render(&["--shading", "scatter", "--shadow-cone", "off"]);
    assert_ne!(lit, unshadowed, "shadows show");
    let brightness = |img: &image::RgbaImage| -> u64 {
        img.pixels()
            .map(|p| u64::from(p[0]) + u64::from(p[1]) + u64::from(p[2]))
            .sum()
    };
    assert!(
        brightness(&unshadowed) > brightness(&lit),
        "shadows darken the cloud"
    );
    let red = render(&[
        "--shading",
        "scatter",
        "--light",
        "-1,0.5,0.2,1,0,0",
        "--ambient",
        "0",
        "--phase",
        "-0.3",
        "--shadow-cone=0",
    ]);
    assert!(
        red.pixels().all(|p| p[1] == 0 && p[2] == 0),
        "a red light without ambient lights only red"
    );
    assert!(
        red.pixels().any(|p| p[0] > 0),
        "the red light reaches the cloud"
    );
}

#[test]
fn bad_light_values_name_their_flag() {
    for (flag, value) in [
        ("--phase", "1"),
        ("--phase", "-1.5"),
        ("--light", "0,0,0"),
        ("--light", "1,2"),
        ("--light", "1,2,3,1,-1,0"),
        ("--shadow-cone", "95"),
        ("--shadow-cone", "abc"),
        ("--ambient", "-1"),
        ("--emission", "-0.5"),
    ] {
        assert_user_error(
            &[
                "render",
                "noise",
                "--shading",
                "scatter",
                flag,
                value,
                "-o",
                "x.png",
            ],
            flag,
        );
    }
}
