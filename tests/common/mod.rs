//! Helpers shared by the physics tests: the paper's bead material and small worlds built
//! directly through the library.
#![allow(dead_code)]

use beadmill::dem::{
    self, Beads, ContactMaterial, ContactModel, Effects, LubricationModel, Numerics, Stiffness,
    Wall, World,
};
use glam::DVec3;

pub const DENSITY: f64 = 6000.0;
pub const D: f64 = 1.8e-3;
pub const A: f64 = 0.9e-3;

/// The paper's material (E = 5 MPa, ν = 0.45, V_c = 1 m/s) with restitution `e` and friction `mu`.
pub fn material(e: f64, mu: f64) -> ContactMaterial {
    ContactMaterial {
        stiffness: Stiffness::Hooke {
            youngs_modulus: 5e6,
            poisson: 0.45,
            characteristic_velocity: 1.0,
        },
        kt_ratio: 2.0 / 7.0,
        gamma_t_ratio: 1.0,
        restitution: e,
        friction: mu,
    }
}

pub fn contact_model(beads: &Beads, e: f64, mu: f64) -> ContactModel {
    let uniform = beads
        .monodisperse()
        .then(|| (beads.radius[0], beads.mass[0]));
    ContactModel::new(material(e, mu), uniform)
}

pub fn lubrication(eta: f64) -> LubricationModel {
    LubricationModel::with_viscosity(eta)
}

/// A world at the automatic time step of its effects (or `dt` if given).
pub fn world(beads: Beads, walls: Vec<Wall>, effects: Effects, dt: Option<f64>) -> World {
    let numerics = Numerics::default();
    let dt = dt.unwrap_or_else(|| {
        let b = dem::stability_bounds(&beads, !walls.is_empty(), &effects, &numerics);
        dem::tightest(&b).expect("some bound").dt()
    });
    World::new(beads, walls, effects, numerics, dt)
}

/// Relative difference |a − b| / |b|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

pub fn v3(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

/// An empty folder of this test process for `what`/`tag`, emptied if a run left it behind.
pub fn fresh_dir(what: &str, tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("beadmill-{what}-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Path of the beadmill binary built with the tests.
pub fn bin() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_BIN_EXE_beadmill"))
}

/// Interrupts `child` as Ctrl-C does (SIGINT) and returns what it printed and how it ended.
pub fn interrupt(child: std::process::Child) -> std::process::Output {
    let ok = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success(), "kill -INT failed");
    child.wait_with_output().unwrap()
}

/// Runs the program: (whether it succeeded, its standard output, its standard error).
pub fn beadmill(args: &[&str]) -> (bool, String, String) {
    let o = std::process::Command::new(bin())
        .args(args)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

/// Overrides that make `ls1-small` a mill of 600 beads at a fifth of the size, run for 20 ms
/// after 5 ms of settling (the sweep and calibration tests).
pub const SMALL_MILL: [&str; 10] = [
    "--set",
    "geometry.scale=0.2",
    "--set",
    "beads.count=600",
    "--set",
    "run.duration=0.02",
    "--set",
    "beads.settle=0.005",
    "--set",
    "run.sample_every=5e-4",
];

/// What a hard case did: whether every step stayed finite (else the error), the most beads
/// outside the walls at any sample, the deepest overlap (fraction of a diameter), the energy
/// balance error over the run, and the world at the end.
pub struct Outcome {
    pub error: Option<beadmill::dem::StepError>,
    pub escaped_max: usize,
    pub max_overlap: f64,
    pub balance: f64,
    pub world: World,
}

/// Builds a scene (a preset name or TOML text) with `--set` overrides; Err is the refusal.
pub fn build(scene: &str, set: &[&str]) -> Result<beadmill::scene::Built, String> {
    use beadmill::scene::{self, SceneSource};
    let source = if scene.contains('\n') {
        SceneSource {
            origin: "test scene".into(),
            text: scene.into(),
        }
    } else {
        SceneSource::resolve(scene).map_err(|e| e.to_string())?
    };
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let sc = scene::load(&source, &set).map_err(|e| e.to_string())?;
    sc.build(&source).map_err(|e| e.to_string())
}

/// Steps `world` for `duration` on the run's driver, sampling it (the guards looking) every
/// `every` seconds and at the end.
pub fn stir(world: World, duration: f64, every: f64) -> Outcome {
    use beadmill::output::Sample;
    use beadmill::run::{energy_balance_error, Driver, Stepped};
    let first = Sample::of(&world);
    let steps = (duration / world.dt).ceil() as u64;
    let mut driver = Driver::new(world, every);
    let mut error = None;
    for k in 1..=steps {
        match driver.step(&mut []).expect("no observer to fail") {
            Stepped::Failed(e) => {
                error = Some(e);
                break;
            }
            Stepped::Step if k == steps => driver.sample(&mut []).unwrap(),
            _ => {}
        }
    }
    let guards = driver.guards();
    let world = driver.world;
    Outcome {
        error,
        escaped_max: guards.escaped_beads_max,
        max_overlap: guards.max_overlap,
        balance: energy_balance_error(&first, &Sample::of(&world)),
        world,
    }
}

/// A settled ls1-small (the stirrer still), shared by the mill's hard cases.
pub fn settled_ls1_small() -> beadmill::dem::DynamicState {
    static STATE: std::sync::OnceLock<beadmill::dem::DynamicState> = std::sync::OnceLock::new();
    STATE
        .get_or_init(|| {
            let built = build("ls1-small", &[]).unwrap();
            let mut world = built.world;
            beadmill::run::settle(&mut world, built.settle, false).unwrap();
            world.dynamic_state()
        })
        .clone()
}

/// ls1-small with the overrides, started from the shared settled state.
pub fn ls1_small_from_settled(set: &[&str]) -> Result<World, String> {
    let built = build("ls1-small", set)?;
    let mut world = built.world;
    world
        .restore(settled_ls1_small())
        .map_err(|e| e.to_string())?;
    Ok(world)
}

/// The beads' angular momentum about the mill's axis (x through the origin): orbital and spin.
pub fn axial_momentum(
    x: &[DVec3],
    v: &[DVec3],
    w: &[DVec3],
    mass: &[f64],
    inv_inertia: &[f64],
) -> f64 {
    (0..x.len())
        .map(|i| mass[i] * x[i].cross(v[i]).x + w[i].x / inv_inertia[i])
        .sum()
}

/// Asserts that each of `keys` in a bench report's case is a finite, positive number.
pub fn assert_positive(case: &serde_json::Value, keys: &[&str]) {
    for k in keys {
        let v = case[k].as_f64().unwrap_or(f64::NAN);
        assert!(v.is_finite() && v > 0.0, "{k} = {v}");
    }
}

/// The figures every case of `bench --json` reports, CPU or GPU.
pub const BENCH_FIGURES: [&str; 4] = [
    "particle_steps_per_s",
    "wall_s",
    "dt",
    "sim_seconds_per_wall_s",
];
