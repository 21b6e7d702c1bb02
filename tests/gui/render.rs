//! The renderer, offscreen on whatever Vulkan driver is present (lavapipe, the CPU driver of
//! `mesa-vulkan-drivers`, on machines without a GPU). Pixels are checked, not just that a frame
//! came back: a bead's disk has the radius and centre perspective predicts, the cut plane hides
//! exactly the beads beyond it, and the colour map's ends come out as the legend's end colours.

use beadmill::render::{Camera, CutMode, CutPlane, FrameParams, Instance, Offscreen, View};
use glam::{DVec3, Vec3};

const W: u32 = 320;
const H: u32 = 240;
const BG: [f64; 3] = [0.0, 0.0, 0.0];

/// An offscreen target of the test size, or `None` (the test skipped) where no adapter exists.
fn offscreen(test: &str) -> Option<Offscreen> {
    crate::adapter_or_skip(test)
        .then(|| Offscreen::new(W, H, &[], (DVec3::splat(-0.01), DVec3::splat(0.01))).unwrap())
}

/// A camera on the −y side looking at the origin along +y (x to the right, z up), 5 cm away.
fn camera() -> Camera {
    Camera {
        target: Vec3::ZERO,
        distance: 0.05,
        yaw: 0.0,
        pitch: 0.0,
        fov_y: 35f32.to_radians(),
    }
}

fn frame(cut: CutPlane, range: (f32, f32)) -> FrameParams {
    FrameParams {
        camera: camera(),
        width: W,
        height: H,
        cut,
        range,
        stirrer_angle: 0.0,
        background: BG,
        show_walls: false,
        viewport: None,
    }
}

fn bead(p: Vec3, r: f32, value: f32) -> Instance {
    Instance {
        centre_radius: [p.x, p.y, p.z, r],
        value,
    }
}

/// Pixels that are not background: (count, mean x, mean y).
fn lit(px: &[u8]) -> (usize, f64, f64) {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for y in 0..H as usize {
        for x in 0..W as usize {
            let p = &px[4 * (y * W as usize + x)..][..3];
            if p.iter().any(|&c| c > 8) {
                n += 1;
                sx += x as f64 + 0.5;
                sy += y as f64 + 0.5;
            }
        }
    }
    (n, sx / n.max(1) as f64, sy / n.max(1) as f64)
}

#[test]
fn one_bead_renders_the_disk_perspective_predicts() {
    let Some(mut off) = offscreen("one_bead_renders_the_disk_perspective_predicts") else {
        return;
    };
    let r = 0.004f32;
    let cam = camera();
    // On the axis: a circle of angular radius asin(r/d) about the centre of the frame.
    let px = off
        .render(
            &frame(CutPlane::default(), (0.0, 1.0)),
            &[bead(Vec3::ZERO, r, 0.5)],
        )
        .unwrap();
    let (n, cx, cy) = lit(px);
    let expect = (H as f64 / 2.0) * ((r as f64 / cam.distance as f64).asin().tan())
        / (cam.fov_y as f64 / 2.0).tan();
    let radius = (n as f64 / std::f64::consts::PI).sqrt();
    assert!(
        (radius - expect).abs() <= 2.0,
        "radius {radius} px, expected {expect}"
    );
    assert!(
        (cx - W as f64 / 2.0).abs() <= 2.0 && (cy - H as f64 / 2.0).abs() <= 2.0,
        "centre {cx}, {cy}"
    );

    // Off the axis, at a known place: the disk is centred where the centre projects.
    let p = Vec3::new(0.006, 0.0, -0.003);
    let f = frame(CutPlane::default(), (0.0, 1.0));
    let px = off.render(&f, &[bead(p, 0.002, 0.5)]).unwrap();
    let (_, cx, cy) = lit(px);
    let (ex, ey) = beadmill::render::project(&f, p).unwrap();
    assert!(
        (cx - ex as f64).abs() <= 2.0 && (cy - ey as f64).abs() <= 2.0,
        "centre ({cx}, {cy}) vs ({ex}, {ey})"
    );
    assert!(
        ex > W as f32 / 2.0 + 20.0 && ey > H as f32 / 2.0 + 5.0,
        "x right, z up: ({ex}, {ey})"
    );
}

#[test]
fn a_cut_plane_hides_exactly_the_beads_beyond_it() {
    let Some(mut off) = offscreen("a_cut_plane_hides_exactly_the_beads_beyond_it") else {
        return;
    };
    let (near, far) = (Vec3::new(-0.008, 0.0, 0.0), Vec3::new(0.008, 0.0, 0.0));
    let beads = [bead(near, 0.003, 0.5), bead(far, 0.003, 0.5)];
    let half = |px: &[u8], right: bool| {
        let mut n = 0;
        for y in 0..H as usize {
            for x in 0..W as usize {
                if (x >= W as usize / 2) == right
                    && px[4 * (y * W as usize + x)..][..3].iter().any(|&c| c > 8)
                {
                    n += 1;
                }
            }
        }
        n
    };
    let px = off
        .render(&frame(CutPlane::default(), (0.0, 1.0)), &beads)
        .unwrap()
        .to_vec();
    let (left0, right0) = (half(&px, false), half(&px, true));
    assert!(left0 > 100 && right0 > 100);
    // x = 0 hides x > 0: the bead on the right goes, the one on the left stays whole.
    let cut = CutPlane {
        normal: Vec3::X,
        offset: 0.0,
        mode: CutMode::HideFar,
    };
    let px = off
        .render(&frame(cut, (0.0, 1.0)), &beads)
        .unwrap()
        .to_vec();
    assert_eq!(half(&px, true), 0);
    assert_eq!(half(&px, false), left0);
    // A slab about x = 0.008 keeps only the right one.
    let slab = CutPlane {
        normal: Vec3::X,
        offset: 0.008,
        mode: CutMode::Slab {
            half_thickness: 0.001,
        },
    };
    let px = off
        .render(&frame(slab, (0.0, 1.0)), &beads)
        .unwrap()
        .to_vec();
    assert_eq!(half(&px, false), 0);
    assert_eq!(half(&px, true), right0);
    // The plane is the same rule the CPU side uses.
    assert!(cut.hides(far) && !cut.hides(near));
}

#[test]
fn the_colour_map_ends_are_the_legends_end_colours() {
    let Some(mut off) = offscreen("the_colour_map_ends_are_the_legends_end_colours") else {
        return;
    };
    let (lo, hi) = (2.0f32, 7.0f32);
    for (value, t) in [(lo, 0.0), (hi, 1.0), (lo - 5.0, 0.0), (hi + 5.0, 1.0)] {
        let px = off
            .render(
                &frame(CutPlane::default(), (lo, hi)),
                &[bead(Vec3::ZERO, 0.004, value)],
            )
            .unwrap();
        let c = 4 * ((H as usize / 2) * W as usize + W as usize / 2);
        let got = [px[c], px[c + 1], px[c + 2]];
        let want = beadmill::plot::colour(t);
        for k in 0..3 {
            assert!(
                (got[k] as i32 - want[k] as i32).abs() <= 3,
                "value {value}: centre pixel {got:?}, legend colour {want:?}"
            );
        }
    }
}

#[test]
fn the_mill_renders_walls_and_beads_from_its_scene() {
    let walls = beadmill::dem::walls::ls1(0.315);
    let r = 0.042 * 0.315;
    let domain = (DVec3::new(0.0, -r, -r), DVec3::new(0.2 * 0.315, r, r));
    if !crate::adapter_or_skip("the_mill_renders_walls_and_beads_from_its_scene") {
        return;
    }
    let mut off = Offscreen::new(W, H, &walls, domain).unwrap();
    let cam = Camera::framing(domain.0.as_vec3(), domain.1.as_vec3(), View::Perspective);
    let mut f = frame(CutPlane::default(), (0.0, 1.0));
    f.camera = cam;
    f.show_walls = true;
    let px = off.render(&f, &[]).unwrap().to_vec();
    let (n, _, _) = lit(&px);
    assert!(n > (W * H / 10) as usize, "walls cover {n} pixels");
    // Frames are opaque, under the translucent chamber too.
    assert!(px.chunks(4).all(|p| p[3] == 255));
    // The stirrer turns: a different angle gives a different picture.
    f.stirrer_angle = 0.5;
    let turned = off.render(&f, &[]).unwrap();
    let differ = px
        .chunks(4)
        .zip(turned.chunks(4))
        .filter(|(a, b)| a != b)
        .count();
    assert!(differ > 100, "{differ} pixels changed");
}

/// The coarse-grained field lands on the cut plane the right way round and coloured like the
/// beads: a 3 × 3 grid on the plane y = 0 whose speed grows with z (0, 1, 2 m/s) shows, with
/// the colour range 0 … 2 m/s, the map's top colour along its top row, its middle along the
/// middle row, its bottom colour at the bottom, and the background where a node holds no beads.
#[test]
fn a_coarse_grained_field_is_drawn_on_its_plane_the_right_way_up() {
    use beadmill::analysis::coarse::{Field, Slab};
    let Some(mut off) = offscreen("a_coarse_grained_field_is_drawn_on_its_plane_the_right_way_up")
    else {
        return;
    };
    let slab = Slab {
        axis: 1,
        at: 0.0,
        thickness: 0.0,
        width: 0.002,
        cell: 0.005,
        lo: [-0.005, -0.005],
        hi: [0.005, 0.005],
    };
    let [nu, nv] = slab.dims();
    assert_eq!([nu, nv], [3, 3]);
    let density = 3800.0;
    let mut f = Field::zeros(nu * nv);
    for iu in 0..nu {
        for iv in 0..nv {
            let k = iu * nv + iv;
            // Node (x = +5 mm, z = −5 mm) is empty.
            if (iu, iv) != (2, 0) {
                f.rho[k] = 0.5 * density;
                f.p[k] = f.rho[k] * DVec3::new(0.0, 0.0, iv as f64);
            }
        }
    }
    let image = beadmill::render::FieldImage::on_slab(&slab, &f, density, false);
    assert_eq!(image.size, [3, 3]);
    assert_eq!(image.max(), 2.0);
    off.renderer
        .set_field(&off.device, &off.queue, Some(&image));
    // Coloured through the beads' range: 0 … 2 m/s.
    let fr = frame(CutPlane::default(), (0.0, 2.0));
    let px = off.render(&fr, &[]).unwrap().to_vec();
    let at = |x: f32, z: f32| {
        let (u, v) = beadmill::render::project(&fr, Vec3::new(x, 0.0, z)).unwrap();
        let c = 4 * (v as usize * W as usize + u as usize);
        [px[c], px[c + 1], px[c + 2]]
    };
    let close = |got: [u8; 3], t: f64| {
        let want = beadmill::plot::colour(t);
        (0..3).all(|k| (got[k] as i32 - want[k] as i32).abs() <= 3)
    };
    for x in [-0.005, 0.0, 0.005] {
        assert!(
            close(at(x, 0.005), 1.0),
            "top row at x = {x}: {:?}",
            at(x, 0.005)
        );
        assert!(
            close(at(x, 0.0), 0.5),
            "middle row at x = {x}: {:?}",
            at(x, 0.0)
        );
    }
    assert!(close(at(-0.005, -0.005), 0.0), "{:?}", at(-0.005, -0.005));
    assert_eq!(
        at(0.005, -0.005),
        [0, 0, 0],
        "the empty node shows the background"
    );
    // Outside the grid's rectangle nothing is drawn.
    assert_eq!(at(0.0, 0.0095), [0, 0, 0]);
    // Removed again, the frame is empty.
    off.renderer.set_field(&off.device, &off.queue, None);
    let (n, _, _) = lit(off.render(&fr, &[]).unwrap());
    assert_eq!(n, 0);
}
