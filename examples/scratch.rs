use beadmill::dem::*;
use glam::DVec3;
fn main() {
    let a = 0.9e-3; let d = 1.8e-3;
    for (e, mu) in [(0.5, 0.3), (0.2, 0.2)] {
    let mut beads = Beads::default();
    beads.push(DVec3::new(0.0, 0.0, a + 1.3e-5), DVec3::new(2.5, 0.0, -1.0), DVec3::ZERO, d, 6000.0);
    let mat = ContactMaterial { stiffness: Stiffness::Hooke{youngs_modulus:5e6, poisson:0.45, characteristic_velocity:1.0}, kt_ratio: 2.0/7.0, gamma_t_ratio:1.0, restitution: e, friction: mu};
    let cm = ContactModel::new(mat, Some((a, beads.mass[0])));
    let eff = Effects { contact: Some(cm), friction: true, ..Default::default() };
    let nm = Numerics::default();
    let walls = vec![Wall::plane(DVec3::ZERO, DVec3::Z)];
    let dt = tightest(&stability_bounds(&beads, true, &eff, &nm)).unwrap().dt();
    let mut w = World::new(beads, walls, eff, nm, dt);
    let (mut jn, mut jt) = (0.0, 0.0);
    for _ in 0..2000 { w.step().unwrap(); jn += w.beads.f[0].z*dt; jt += w.beads.f[0].x*dt;
       if w.beads.f[0].z > 0.0 && w.beads.f[0].x.abs() < 0.999*mu*w.beads.f[0].z { println!("not sliding at t={:.3e}: fz {:.4e} fx {:.4e} z {:.4e}", w.time, w.beads.f[0].z, w.beads.f[0].x, w.beads.x[0].z - a); }
       if w.beads.x[0].z > a + 1e-5 && w.beads.v[0].z > 0.0 { break; } }
    let m = w.beads.mass[0];
    println!("e {e} mu {mu}: Jn/m {:.5} (expect {:.5}), Jt/m {:.5} (expect {:.5}) v {:?}", jn/m, 1.0+e, jt/m, -mu*(1.0+e), w.beads.v[0]);
    }
}
