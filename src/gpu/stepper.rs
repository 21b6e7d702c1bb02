//! Beads being stepped on the device: the buffers made from an [`Input`], the step's kernels
//! in order, and what the host reads back (states, sums, guards, the stage profile).

use super::*;
use crate::dem::films::FilmStats;
use std::sync::OnceLock;

impl Compute {
    /// Each bead's total contact force, summed over its partners on the device (the dashpots
    /// see the velocities `v`; with friction the tangential springs start unstretched).
    pub fn contact_forces(&self, input: &Input) -> Result<Vec<DVec3>, GpuError> {
        let s = self.stepper(input)?;
        s.read(&s.buffers[FORCES])
    }

    /// The beads on the device, their neighbour list built and their forces computed once.
    pub fn stepper(&self, c: &Input) -> Result<Stepper, GpuError> {
        let n = c.x.len();
        let lens = [
            c.v.len(),
            c.w.len(),
            c.radius.len(),
            c.mass.len(),
            c.inv_inertia.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(GpuError::Input(format!(
                "{n} positions; velocities, spins, radii, masses, inverse inertias {lens:?}: \
                 expected n of each"
            )));
        }
        if n == 0 {
            return Err(GpuError::Input("no beads".into()));
        }
        if c.x.iter().chain(c.v).chain(c.w).any(|v| !v.is_finite()) {
            return Err(GpuError::Input(
                "a position, velocity or spin is not finite".into(),
            ));
        }
        if n > 1 << 24 {
            return Err(GpuError::Input(format!("{n} beads: at most 2^24")));
        }
        let walls = c.walls.as_ref().map_or(&[][..], |w| w.walls);
        if walls.len() > MAX_WALLS {
            return Err(GpuError::Input(format!(
                "{} walls: at most {MAX_WALLS}",
                walls.len()
            )));
        }
        let a_max = c.radius.iter().fold(0.0f64, |m, &a| m.max(a));
        if c.films.is_some() && c.radius.iter().any(|&a| a != c.radius[0]) {
            return Err(GpuError::Input(
                "the GPU films take one set of resistance factors: beads of one size only".into(),
            ));
        }
        let outer = c.films.map_or(0.0, |l| l.outer_cutoff);
        let reach = 2.0 * a_max * (1.0 + outer) + c.skin;
        if !(c.skin >= 0.0 && c.cell >= reach) {
            return Err(GpuError::Input(format!(
                "cells of {:e} m with a skin of {:e} m: a cell must hold the largest reach, \
                 two radii (and the films' reach beyond them) and the skin, {reach:e} m",
                c.cell, c.skin
            )));
        }
        // The position of each bead as its cell and its offset within it.
        let mut cells = Vec::with_capacity(n);
        let mut offsets = Vec::with_capacity(n);
        let mut fractions = Vec::with_capacity(2 * n);
        for (id, (x, a)) in c.x.iter().zip(c.radius).enumerate() {
            let (k, o) = split(*x, c.cell);
            // Each bead's id, its index here, travels with its cell when the beads are sorted.
            cells.push([k[0], k[1], k[2], id as i32]);
            offsets.push([o.x as f32, o.y as f32, o.z as f32, *a as f32]);
            let f = (o / c.cell)
                .to_array()
                .map(|f| fraction(f.clamp(0.0, 1.0 - f64::EPSILON)));
            fractions.push([f[0].0, f[1].0, f[2].0, 0]);
            fractions.push([f[0].1, f[1].1, f[2].1, 0]);
        }
        let velocities: Vec<[f32; 4]> =
            c.v.iter()
                .zip(c.mass)
                .map(|(v, m)| [v.x as f32, v.y as f32, v.z as f32, (1.0 / m) as f32])
                .collect();
        // The buckets: cells of a grid about the beads, whole blocks of the scan's 256.
        let bits = grid_bits(&cells);
        let buckets = 1u32 << bits.iter().sum::<u32>();
        let blocks = buckets / SCAN_BLOCK;
        // Dispatches in two dimensions past 65,535 workgroups, one row's width for all (the
        // shader's `params.row`: a bead is x + y row).
        let row = (n as u32).max(buckets).div_ceil(WORKGROUP).min(65_535) * WORKGROUP;
        // (a grid of one row only as wide as its count: on a CPU driver each workgroup that
        // returns at once still costs its launch)
        let grid = |count: u32| {
            (
                count.div_ceil(WORKGROUP).min(row / WORKGROUP),
                count.div_ceil(row),
            )
        };
        let params = Params::of(c, row, bits);
        let rotation = c.walls.as_ref().map_or(Rotation::default(), |w| w.rotation);
        let step = |omega: f64| turns(omega * c.dt / std::f64::consts::TAU);
        let (at, by) = (
            turns(rotation.angle / std::f64::consts::TAU),
            step(rotation.omega),
        );
        let turning = Turning {
            hi: (at >> 32) as u32,
            lo: at as u32,
            step_hi: (by >> 32) as u32,
            step_lo: by as u32,
            dir: [rotation.angle.cos() as f32, rotation.angle.sin() as f32],
            omega: rotation.omega as f32,
            taken: 0,
        };
        let mut speeds: Vec<[u32; 4]> = c
            .speeds
            .iter()
            .map(|&omega| {
                let by = step(omega);
                [(by >> 32) as u32, by as u32, (omega as f32).to_bits(), 1]
            })
            .collect();
        if speeds.is_empty() {
            speeds.push([0; 4]);
        }
        let mut gpu_walls: Vec<GpuWall> = walls.iter().map(|w| gpu_wall(w, c.cell)).collect();
        if gpu_walls.is_empty() {
            // A scene without walls still binds a buffer of one.
            gpu_walls.push(GpuWall::zeroed());
        }
        let spins: Vec<[f32; 4]> =
            c.w.iter()
                .zip(c.inv_inertia)
                .map(|(w, ii)| [w.x as f32, w.y as f32, w.z as f32, *ii as f32])
                .collect();
        let d = &self.device;
        let init = |label, contents: &[u8], usage| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let rw = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let zeroed = |label, size: usize| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: rw,
                mapped_at_creation: false,
            })
        };
        let zeros = vec![[0f32; 4]; n];
        let entries = n * ROW as usize;
        // The implicit films' buffers, one vec4 where there are none.
        let films = |bytes: usize| if c.implicit.is_some() { bytes } else { 16 };
        // The list starts stale: the first build runs with the first forces.
        let flags = [1u32, 0, 0, NONE, NONE, NONE, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        // In the order of their bindings.
        let buffers: [wgpu::Buffer; BINDINGS] = [
            init(
                "params",
                bytemuck::bytes_of(&params),
                wgpu::BufferUsages::UNIFORM,
            ),
            init("cells", bytemuck::cast_slice(&cells), rw),
            init("offsets", bytemuck::cast_slice(&offsets), rw),
            init("velocities", bytemuck::cast_slice(&velocities), rw),
            init(
                "end-of-step velocities",
                bytemuck::cast_slice(&velocities),
                rw,
            ),
            zeroed("row lengths", 8 * n),
            zeroed("partners", 4 * entries),
            init("forces", bytemuck::cast_slice(&zeros), rw),
            init("spins", bytemuck::cast_slice(&spins), rw),
            init("end-of-step spins", bytemuck::cast_slice(&spins), rw),
            init("torques", bytemuck::cast_slice(&zeros), rw),
            zeroed("history", 16 * entries),
            zeroed("new partners", 4 * entries),
            zeroed("new history", 16 * entries),
            zeroed("bucket starts", 4 * (buckets as usize + 1)),
            zeroed("bucket counts", 4 * buckets as usize),
            zeroed("beads by bucket", 4 * n),
            init("cells at the build", bytemuck::cast_slice(&cells), rw),
            init("offsets at the build", bytemuck::cast_slice(&offsets), rw),
            init("list flags", bytemuck::cast_slice(&flags), rw),
            init("walls", bytemuck::cast_slice(&gpu_walls), rw),
            zeroed("wall history", 16 * n * walls.len().max(1)),
            zeroed("wall masks", 4 * n),
            zeroed("sums", 32 * n),
            init("turning", bytemuck::bytes_of(&turning), rw),
            init("fractions", bytemuck::cast_slice(&fractions), rw),
            zeroed("scan blocks", 4 * blocks as usize),
            zeroed("guards seen", 16 * n),
            init("speeds", bytemuck::cast_slice(&speeds), rw),
            zeroed(
                "state being re-sorted",
                if c.resort {
                    let record = if c.implicit.is_some() { FILM_RECORD } else { 0 };
                    16 * n * (RECORD + record + walls.len())
                } else {
                    16
                },
            ),
            zeroed("films", films(16 * entries)),
            // The solver's thirteen vectors, the preconditioner, the dot products' shares, the
            // solver's scalars and the beads' films at the walls.
            zeroed(
                "films' solve",
                films(
                    16 * ((2 * 13 + 6) * n
                        + n.div_ceil(WORKGROUP as usize)
                        + 2
                        + 2 * n * walls.len()),
                ),
            ),
        ];
        let bind = bind_in_order(d, "beads", &self.layout, &buffers.each_ref());
        let beads = grid(n as u32);
        let over = |o: Over| match o {
            Over::Beads => beads,
            Over::Buckets => grid(buckets),
            Over::Blocks => (blocks.min(65_535), blocks.div_ceil(65_535)),
            Over::Once => (1, 1),
        };
        // Without walls neither the stirrer's turning nor the wall contacts are dispatched.
        let mut forces = vec![Kernel::Direct(self.contact.clone(), beads)];
        let films = c.implicit.map(|(_, iterations)| {
            let most = iterations.min(MAX_ITERATIONS) as usize;
            FilmSolve {
                kernels: self.films.clone(),
                beads,
                most,
                budget: most,
                unconverged: 0,
            }
        });
        let mut step = vec![Kernel::Direct(self.drift.clone(), beads)];
        let mut stages = vec!["drift"];
        if !walls.is_empty() {
            forces.push(Kernel::Direct(self.wall_contacts.clone(), beads));
            step.push(Kernel::Direct(self.turn.clone(), (1, 1)));
            stages.push("walls");
        }
        // The build's kernels dispatched as `plan_build` plans them: their full grids while
        // the list is stale, nothing while it is fresh; the beads' re-sorting only where asked.
        let building = |name: &str| c.resort || !SORTING.contains(&name);
        let mut plan: Vec<u32> = self
            .build
            .iter()
            .flat_map(|(_, _, o)| {
                let (gx, gy) = over(*o);
                [gx, gy, 1]
            })
            .collect();
        plan.resize(2 * plan.len(), 0);
        // The films' iterations: their workgroups as planned, and the beads' grid to plan.
        plan.extend([0, 0, 0, beads.0, beads.1, 1]);
        let plan = init(
            "build plan",
            bytemuck::cast_slice(&plan),
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
        );
        let plan_bind = bind_in_order(d, "build plan", &self.plan_layout, &[&plan]);
        step.push(Kernel::Plan(self.plan_build.clone()));
        stages.push("neighbours");
        let planned = 12 * self.build.len() as u64;
        debug_assert_eq!(2 * planned, CG_GRID_AT, "the build plan's layout");
        let before = step.len();
        step.extend(
            self.build
                .iter()
                .enumerate()
                .filter(|(_, (name, _, _))| building(name))
                .map(|(k, (_, p, _))| Kernel::Planned(p.clone(), planned + 12 * k as u64)),
        );
        stages.extend((before..step.len()).map(|_| "neighbours"));
        step.extend(forces.iter().cloned());
        stages.push("pairs");
        if !walls.is_empty() {
            stages.push("walls");
        }
        step.push(Kernel::Direct(self.kick.clone(), beads));
        stages.push("kick");
        let first: Vec<_> = self
            .build
            .iter()
            .filter(|(name, _, _)| building(name))
            .map(|(_, k, o)| Kernel::Direct(k.clone(), over(*o)))
            .collect();
        let mut s = Stepper {
            device: self.device.clone(),
            queue: self.queue.clone(),
            timestamps: self.timestamps,
            walls: walls.to_vec(),
            n,
            cell: c.cell,
            step: Vec::new(),
            stages: Vec::new(),
            rest: (step, stages),
            films,
            buffers,
            bind,
            plan,
            plan_bind,
            canvas: None,
            order: OnceLock::new(),
        };
        s.assemble();
        // The list built, then the forces: evaluated here (the sums and guards of the state
        // start from them), and, for a world's step gone on from, its springs taken over before
        // and again after (the evaluation stretches them by a step's slip) and its own forces.
        s.run(&first, 1);
        s.check()?;
        if let Some(g) = &c.continued {
            s.write_springs(g)?;
        }
        s.run(&forces, 1);
        s.check()?;
        if let Some(g) = &c.continued {
            s.write_springs(g)?;
            if g.forces.len() != n || g.torques.len() != n {
                return Err(GpuError::Input(format!(
                    "{n} beads, {} forces and {} torques to go on from",
                    g.forces.len(),
                    g.torques.len()
                )));
            }
            // The device's forces are the contacts' and the walls'; gravity is added in the kick.
            let forces: Vec<DVec3> = g
                .forces
                .iter()
                .zip(c.mass)
                .map(|(f, m)| *f - c.gravity * *m)
                .collect();
            s.write(FORCES, &forces, 1)?;
            s.write(TORQUES, g.torques, 1)?;
        }
        Ok(s)
    }
}

/// Where in the build plan the implicit films' iterations read their workgroups, bytes (the
/// shader's CG_GRID, past the build's eleven kernels' grids and their copies).
const CG_GRID_AT: u64 = 4 * 66;

/// The implicit films of a stepper: their kernels, and how many iterations a step gives each
/// solve. The budget starts at the most a solve may take and then follows what the solves take
/// (twice the most seen and four more, at least eight: [`Stepper::follow_solves`]); a solve that
/// runs out of it (counted unconverged) puts it back at the most. So a run's results are those
/// of the whole budget unless its summary counts unconverged solves.
struct FilmSolve {
    kernels: FilmKernels,
    beads: (u32, u32),
    /// `numerics.film_max_iterations`, at most [`MAX_ITERATIONS`].
    most: usize,
    budget: usize,
    /// The unconverged solves counted when the budget was last set.
    unconverged: u32,
}

impl FilmSolve {
    /// The budget that follows the solves: the most one may take where a solve has stopped
    /// unconverged since the budget was set below that, else twice the `most_taken` and four
    /// more, at least eight.
    fn next_budget(&self, most_taken: usize, unconverged: u32) -> usize {
        next_budget(
            self.budget,
            self.most,
            self.unconverged < unconverged,
            most_taken,
        )
    }
}

/// [`FilmSolve::next_budget`]: from the `budget` a solve had, the `most` it may take, whether
/// some solve stopped unconverged since, and the most iterations a solve has taken.
fn next_budget(budget: usize, most: usize, ran_out: bool, most_taken: usize) -> usize {
    if ran_out && budget < most {
        most
    } else {
        (2 * most_taken + 4).max(8).min(most)
    }
}

impl FilmKernels {
    /// The implicit films' kernels of a step, each solve given `iterations`: those it does not
    /// need have no workgroups.
    fn step(&self, beads: (u32, u32), iterations: usize) -> Vec<Kernel> {
        let f = self;
        let direct = |p: &wgpu::ComputePipeline| Kernel::Direct(p.clone(), beads);
        let planned = |p: &wgpu::ComputePipeline| Kernel::Planned(p.clone(), CG_GRID_AT);
        let mut out = vec![direct(&f.build), direct(&f.rhs), direct(&f.guess)];
        for solve in 0..2 {
            out.push(direct(&f.start[solve]));
            out.push(Kernel::Plan(f.begin[solve].clone()));
            for _ in 0..iterations {
                out.extend([
                    planned(&f.kp),
                    Kernel::Plan(f.alpha.clone()),
                    planned(&f.update),
                    Kernel::Plan(f.beta.clone()),
                    planned(&f.direction),
                ]);
            }
            out.push(Kernel::Direct(f.end_solve.clone(), (1, 1)));
        }
        out.push(direct(&f.end));
        out
    }
}

/// Beads being stepped on the device: velocity Verlet with the contact, the neighbour list
/// rebuilt on the device when it goes stale.
pub struct Stepper {
    pub(super) device: wgpu::Device,
    pub(super) queue: wgpu::Queue,
    /// Whether the device times passes, for [`Stepper::profile`].
    timestamps: bool,
    pub(super) n: usize,
    pub(super) cell: f64,
    /// The walls, to name one in a message.
    walls: Vec<Wall>,
    /// A step's kernels, in order, with their workgroups.
    step: Vec<Kernel>,
    /// The stage of the step each kernel belongs to, for [`Stepper::profile`].
    stages: Vec<&'static str>,
    /// The step's kernels after the implicit films' and their stages.
    rest: (Vec<Kernel>, Vec<&'static str>),
    films: Option<FilmSolve>,
    /// The buffers of `shaders/contact.wgsl`, indexed by binding.
    pub(super) buffers: [wgpu::Buffer; BINDINGS],
    bind: wgpu::BindGroup,
    /// The build's workgroups (`build_plan` in the shader), and its bind group.
    plan: wgpu::Buffer,
    plan_bind: wgpu::BindGroup,
    /// Where the beads are painted for the renderer, made at the first [`Stepper::paint`].
    pub(super) canvas: Option<super::paint::Canvas>,
    /// The bead in each slot ([`Stepper::order`]) as last read back: a build may re-sort the
    /// beads, so steps forget it.
    order: OnceLock<Vec<usize>>,
}

/// The bindings read back (or painted from).
pub(super) const CELLS: usize = 1;
pub(super) const OFFSETS: usize = 2;
pub(super) const VELOCITIES: usize = 3;
const LENGTHS: usize = 5;
const PARTNERS: usize = 6;
const FORCES: usize = 7;
pub(super) const SPINS: usize = 8;
const TORQUES: usize = 10;
const FLAGS: usize = 19;
pub(super) const SUMS: usize = 23;
const TURNING: usize = 24;
const FRACTIONS: usize = 25;
pub(super) const SEEN: usize = 27;
const HISTORY: usize = 11;
const WALL_HISTORY: usize = 21;

/// A kernel of the step and how it is dispatched.
#[derive(Clone)]
enum Kernel {
    /// Over a grid of workgroups.
    Direct(wgpu::ComputePipeline, (u32, u32)),
    /// `plan_build`, with the build plan bound.
    Plan(wgpu::ComputePipeline),
    /// A kernel of the build, its workgroups read from the build plan at this byte offset.
    Planned(wgpu::ComputePipeline, u64),
}

impl Stepper {
    /// Dispatches `kernels` in order, `times` over, and submits them.
    fn run(&self, kernels: &[Kernel], times: usize) {
        let c = self;
        let mut enc = c.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_bind_group(0, &self.bind, &[]);
            for _ in 0..times {
                for k in kernels {
                    self.dispatch(&mut pass, k);
                }
            }
        }
        c.queue.submit([enc.finish()]);
    }

    /// Records `k` into a pass whose group 0 is bound.
    fn dispatch(&self, pass: &mut wgpu::ComputePass, k: &Kernel) {
        match k {
            Kernel::Direct(p, (gx, gy)) => {
                pass.set_pipeline(p);
                pass.dispatch_workgroups(*gx, *gy, 1);
            }
            Kernel::Plan(p) => {
                pass.set_pipeline(p);
                pass.set_bind_group(1, &self.plan_bind, &[]);
                pass.dispatch_workgroups(1, 1, 1);
            }
            Kernel::Planned(p, offset) => {
                pass.set_pipeline(p);
                pass.dispatch_workgroups_indirect(&self.plan, *offset);
            }
        }
    }

    /// `k` steps: each the first half kick and drift, the neighbour list rebuilt if a bead
    /// has moved half the skin since its last build, the forces at the new positions, the
    /// second half kick, as `dem::World::step` orders them. Fails if a row of the list
    /// overflowed on the way.
    pub fn steps(&mut self, k: usize) -> Result<(), GpuError> {
        self.submit(k);
        self.check()?;
        self.follow_solves().map(|_| ())
    }

    /// The step's kernels: the implicit films' with their budget of iterations, then the rest.
    fn assemble(&mut self) {
        let (rest, stages) = &self.rest;
        self.step = match &self.films {
            Some(f) => f.kernels.step(f.beads, f.budget),
            None => Vec::new(),
        };
        self.stages = vec!["films"; self.step.len()];
        self.step.extend(rest.iter().cloned());
        self.stages.extend(stages.iter().copied());
    }

    /// The implicit films' budget of iterations a solve, once the steps submitted are done:
    /// twice the most the solves have taken and four more (at least eight), or the most a solve
    /// may take where a solve has run out of the budget since it was last set (see
    /// [`FilmSolve`]). Returns the solves so far ([`Stepper::film_stats`]), None without
    /// implicit films.
    pub fn follow_solves(&mut self) -> Result<Option<FilmStats>, GpuError> {
        let Some(f) = &self.films else {
            return Ok(None);
        };
        let s = self.film_stats()?;
        let unconverged = s.unconverged as u32;
        let budget = f.next_budget(s.max_iterations as usize, unconverged);
        let changed = budget != f.budget;
        if let Some(f) = &mut self.films {
            f.budget = budget;
            f.unconverged = unconverged;
        }
        if changed {
            self.assemble();
        }
        Ok(Some(s))
    }

    /// `k` steps submitted as [`Stepper::steps`] takes them, without waiting for them or
    /// looking at the flags: [`Stepper::check`] says later whether they went well.
    pub fn submit(&mut self, k: usize) {
        self.order = OnceLock::new();
        const PER_SUBMIT: usize = 256;
        let mut left = k;
        while left > 0 {
            let m = left.min(PER_SUBMIT);
            self.run(&self.step, m);
            left -= m;
        }
    }

    /// `k` steps as [`Stepper::steps`] takes them, each kernel in a pass of its own timed on the
    /// device (timestamp queries at the pass's start and end): the device's seconds per step
    /// in each stage — films (the implicit films' solve, where there is one), drift, walls (the
    /// stirrer's turn and the wall contacts), neighbours (the list's eleven kernels, which do
    /// nothing unless it is stale: a build's cost is spread over the steps between builds),
    /// pairs (contact and explicit films) and kick — in the order of the step. None where the
    /// device has no timestamp queries.
    pub fn profile(&mut self, k: usize) -> Result<Option<Vec<(&'static str, f64)>>, GpuError> {
        self.order = OnceLock::new();
        let c = &*self;
        if !c.timestamps || k == 0 {
            return Ok(None);
        }
        let m = self.step.len();
        let queries = c.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("stages"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * m as u32,
        });
        let resolved = c.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("stage times"),
            size: 16 * m as u64,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let tick = c.queue.get_timestamp_period() as f64 * 1e-9;
        let mut seconds = vec![0.0; m];
        for _ in 0..k {
            let mut enc = c.device.create_command_encoder(&Default::default());
            for (i, kernel) in self.step.iter().enumerate() {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: None,
                    timestamp_writes: Some(wgpu::ComputePassTimestampWrites {
                        query_set: &queries,
                        beginning_of_pass_write_index: Some(2 * i as u32),
                        end_of_pass_write_index: Some(2 * i as u32 + 1),
                    }),
                });
                pass.set_bind_group(0, &self.bind, &[]);
                self.dispatch(&mut pass, kernel);
            }
            enc.resolve_query_set(&queries, 0..2 * m as u32, &resolved, 0);
            c.queue.submit([enc.finish()]);
            let t: Vec<u64> = self.read_raw(&resolved, 2 * m)?;
            for (i, s) in seconds.iter_mut().enumerate() {
                *s += t[2 * i + 1].saturating_sub(t[2 * i]) as f64 * tick;
            }
        }
        self.check()?;
        let mut by_stage: Vec<(&'static str, f64)> = Vec::new();
        for (stage, s) in self.stages.iter().zip(&seconds) {
            let per_step = s / k as f64;
            match by_stage.iter_mut().find(|(n, _)| n == stage) {
                Some(e) => e.1 += per_step,
                None => by_stage.push((stage, per_step)),
            }
        }
        Ok(Some(by_stage))
    }

    /// The flags, once the steps submitted are done: an error if a row overflowed, a bead's
    /// state is not finite or a bead's centre went into a wall (the lowest such bead named, by
    /// its index in the input).
    pub fn check(&self) -> Result<(), GpuError> {
        let f = self.flags()?;
        if f[3] != NONE {
            return Err(GpuError::NonFinite { bead: f[3] });
        }
        if f[4] != NONE {
            return Err(GpuError::InWall {
                bead: f[4],
                wall: self
                    .walls
                    .get(f[5] as usize)
                    .map_or_else(|| format!("wall {}", f[5]), |w| w.describe()),
            });
        }
        match f[1] {
            0 => Ok(()),
            found => Err(GpuError::Crowded(found)),
        }
    }

    /// The turning walls' angle, rad in [0, 2π) (from its 64-bit fraction of a turn), and their
    /// angular velocity about x now, rad/s.
    pub fn stirrer(&self) -> Result<(f64, f64), GpuError> {
        let t: Vec<Turning> = self.read_raw(&self.buffers[TURNING], 1)?;
        let turns = (((t[0].hi as u64) << 32) | t[0].lo as u64) as f64 * 2f64.powi(-64);
        Ok((turns * std::f64::consts::TAU, t[0].omega as f64))
    }

    /// The guards of `summary.json` the device keeps per bead, over every step since the last
    /// call (or since the start, the first forces included); they start again from zero.
    pub fn take_guards(&mut self) -> Result<Guards, GpuError> {
        let per_bead: Vec<[f32; 4]> = self.read_raw(&self.buffers[SEEN], self.n)?;
        let c = &*self;
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.buffers[SEEN], 0, None);
        c.queue.submit([enc.finish()]);
        Ok(per_bead.iter().fold(Guards::default(), |g, b| Guards {
            deepest_overlap: g.deepest_overlap.max(b[0] as f64),
            fastest: g.fastest.max(b[1] as f64),
        }))
    }

    /// The contacts (bead–bead and bead–wall) and the films between beads at the last step, as
    /// `Tally::contacts + wall_contacts` and `Tally::lubricated_pairs` count them on the CPU.
    pub fn counts(&self) -> Result<(u64, u64), GpuError> {
        let per_bead: Vec<[f32; 4]> = self.read_raw(&self.buffers[SEEN], self.n)?;
        // Half-counts: exact in f32, and in their f64 sum.
        let (c, f) = per_bead
            .iter()
            .fold((0.0, 0.0), |(c, f), b| (c + b[2] as f64, f + b[3] as f64));
        Ok((c.round() as u64, f.round() as u64))
    }

    fn flags(&self) -> Result<[u32; 8], GpuError> {
        let f: Vec<u32> = self.read_raw(&self.buffers[FLAGS], 8)?;
        Ok(std::array::from_fn(|k| f[k]))
    }

    /// What the walls and gravity did and what was dissipated since the last call (or since
    /// the start, the first forces included), summed in f64 over the beads, with the springs'
    /// energy now; the device's sums start again from zero (each bead's in f32: take them every
    /// few hundred steps).
    pub fn take_sums(&mut self) -> Result<Sums, GpuError> {
        let per_slot: Vec<[f32; 4]> = self.read_raw(&self.buffers[SUMS], 2 * self.n)?;
        let ids = self.order()?;
        let c = &*self;
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.buffers[SUMS], 0, None);
        c.queue.submit([enc.finish()]);
        // Summed in the input's order, whatever slots the beads are in.
        Ok(Sums::of(&in_input_order(ids, &per_slot, 2)))
    }

    /// How many times the neighbour list has been built (the first build included).
    pub fn builds(&self) -> Result<u32, GpuError> {
        Ok(self.flags()?[2])
    }

    /// The implicit films' solves so far: their number, iterations, those stopped unconverged
    /// and the most iterations one took (the CPU's [`FilmStats`], less its times).
    pub fn film_stats(&self) -> Result<FilmStats, GpuError> {
        let s: Vec<u32> = self.read_raw(&self.buffers[FLAGS], 16)?;
        Ok(FilmStats {
            solves: s[8] as u64,
            iterations: s[9] as u64,
            unconverged: s[10] as u64,
            max_iterations: s[11] as u64,
            ..Default::default()
        })
    }

    /// The entries of the neighbour list now (each pair at both of its beads).
    pub fn entries(&self) -> Result<usize, GpuError> {
        let lengths: Vec<[u32; 2]> = self.read_raw(&self.buffers[LENGTHS], self.n)?;
        Ok(lengths.iter().map(|l| l[0] as usize).sum())
    }

    /// Puts a world's springs on the list's entries (each pair's at both of its beads, the
    /// second seeing it turned) and on the beads' walls. A spring whose pair is not listed
    /// (the beads farther apart than a_i + a_j + skin) is an error.
    fn write_springs(&self, g: &Continued) -> Result<(), GpuError> {
        // The rows by id, each in order of ids as on the device: an entry's place in its row
        // is its place there.
        let rows = self.neighbours()?;
        let stride = ROW as usize;
        let mut history = vec![[0f32; 4]; self.n * stride];
        for &(i, j, u) in &g.pairs {
            let (i, j) = (i as usize, j as usize);
            let mut put = |a: usize, b: usize, u: DVec3| match rows
                .get(a)
                .map(|r| r.binary_search(&(b as u32)))
            {
                Some(Ok(k)) => {
                    history[a * stride + k] = u.as_vec3().extend(0.0).to_array();
                    Ok(())
                }
                _ => Err(GpuError::Input(format!(
                    "beads {a} and {b} hold a contact's spring but are not neighbours"
                ))),
            };
            put(i, j, u)?;
            put(j, i, -u)?;
        }
        let ids = self.order()?;
        self.queue.write_buffer(
            &self.buffers[HISTORY],
            0,
            bytemuck::cast_slice(&in_slot_order(ids, &history, stride)),
        );
        if !self.walls.is_empty() && g.walls.len() == self.n * self.walls.len() {
            self.write(WALL_HISTORY, &g.walls, self.walls.len())?;
        }
        Ok(())
    }

    /// The contacts' springs, as [`crate::dem::World::springs`] gives them: each listed pair's
    /// that holds one (i < j, as bead i sees it) and each bead's with each wall (empty without
    /// walls).
    pub fn springs(&self) -> Result<(crate::dem::PairSprings, Vec<DVec3>), GpuError> {
        let rows = self.neighbours()?;
        let stride = ROW as usize;
        let history: Vec<[f32; 4]> = self.read_raw(&self.buffers[HISTORY], self.n * stride)?;
        let history = in_input_order(self.order()?, &history, stride);
        let mut pairs = Vec::new();
        for (i, row) in rows.iter().enumerate() {
            for (k, &j) in row.iter().enumerate() {
                let u = history[i * stride + k];
                if (i as u32) < j && u[..3] != [0.0; 3] {
                    pairs.push((
                        i as u32,
                        j,
                        DVec3::new(u[0] as f64, u[1] as f64, u[2] as f64),
                    ));
                }
            }
        }
        let walls = if self.walls.is_empty() {
            Vec::new()
        } else {
            self.read_beads(&self.buffers[WALL_HISTORY], self.walls.len())?
        };
        Ok((pairs, walls))
    }

    /// Each bead's row of the neighbour list by ids, in increasing order, in the order of the
    /// input.
    pub fn neighbours(&self) -> Result<Vec<Vec<u32>>, GpuError> {
        let lengths: Vec<[u32; 2]> = self.read_raw(&self.buffers[LENGTHS], self.n)?;
        let partners: Vec<u32> = self.read_raw(&self.buffers[PARTNERS], self.n * ROW as usize)?;
        let ids = self.order()?;
        let mut rows = vec![Vec::new(); self.n];
        for (s, (l, row)) in lengths
            .iter()
            .zip(partners.chunks(ROW as usize))
            .enumerate()
        {
            rows[ids[s]] = row[..l[0] as usize]
                .iter()
                .map(|&j| ids[j as usize] as u32)
                .collect();
        }
        Ok(rows)
    }

    /// The bead in each of the device's slots, by its index in the input (read back once
    /// after each round of steps).
    pub fn order(&self) -> Result<&[usize], GpuError> {
        if let Some(ids) = self.order.get() {
            return Ok(ids);
        }
        let cells: Vec<[i32; 4]> = self.read_raw(&self.buffers[CELLS], self.n)?;
        Ok(self
            .order
            .get_or_init(|| cells.iter().map(|k| k[3] as usize).collect()))
    }

    /// The positions (each from its cell and its 64-bit fraction of it, in f64).
    pub fn positions(&self) -> Result<Vec<DVec3>, GpuError> {
        let cells: Vec<[i32; 4]> = self.read_raw(&self.buffers[CELLS], self.n)?;
        let fractions: Vec<[u32; 4]> = self.read_raw(&self.buffers[FRACTIONS], 2 * self.n)?;
        let mut x = vec![DVec3::ZERO; self.n];
        for (k, f) in cells.iter().zip(fractions.chunks(2)) {
            let at = |a: usize| {
                (k[a] as f64 + (f[0][a] as f64 + f[1][a] as f64 * 2f64.powi(-32)) * 2f64.powi(-32))
                    * self.cell
            };
            x[k[3] as usize] = DVec3::new(at(0), at(1), at(2));
        }
        Ok(x)
    }

    /// The velocities (after the last step's second half kick).
    pub fn velocities(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[VELOCITIES])
    }

    /// Each bead's force at the last step (contacts and walls, without gravity).
    pub fn forces(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[FORCES])
    }

    /// Each bead's torque at the last step.
    pub fn torques(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[TORQUES])
    }

    /// The spins (after the last step's second half kick).
    pub fn spins(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[SPINS])
    }

    /// A buffer of one vec4 a bead, read back as vectors in the order of the input.
    fn read(&self, b: &wgpu::Buffer) -> Result<Vec<DVec3>, GpuError> {
        self.read_beads(b, 1)
    }

    /// A buffer of `per` vec4s a bead, read back as vectors in the order of the input.
    fn read_beads(&self, b: &wgpu::Buffer, per: usize) -> Result<Vec<DVec3>, GpuError> {
        let raw: Vec<[f32; 4]> = self.read_raw(b, self.n * per)?;
        Ok(in_input_order(self.order()?, &raw, per)
            .iter()
            .map(|f| DVec3::new(f[0] as f64, f[1] as f64, f[2] as f64))
            .collect())
    }

    /// Vectors in the order of the input, `per` a bead, written into a buffer of vec4s at the
    /// beads' slots, rounded to f32.
    fn write(&self, binding: usize, v: &[DVec3], per: usize) -> Result<(), GpuError> {
        let raw: Vec<[f32; 4]> = v
            .iter()
            .map(|u| u.as_vec3().extend(0.0).to_array())
            .collect();
        let raw = in_slot_order(self.order()?, &raw, per);
        self.queue
            .write_buffer(&self.buffers[binding], 0, bytemuck::cast_slice(&raw));
        Ok(())
    }

    /// The first `count` elements of a buffer, copied back.
    pub(super) fn read_raw<T: Pod>(
        &self,
        b: &wgpu::Buffer,
        count: usize,
    ) -> Result<Vec<T>, GpuError> {
        let c = self;
        let size = (std::mem::size_of::<T>() * count) as u64;
        let readback = c.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(b, 0, &readback, 0, size);
        c.queue.submit([enc.finish()]);
        let slice = readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        c.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        readback.unmap();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    /// The films' budget of iterations: twice the most taken and four more, at least eight and at
    /// most the most a solve may take (also where that is below eight); back at the most once a
    /// solve has run out of a smaller budget, but not for solves that stop at the most itself
    /// (they are the scene's limit, not the budget's).
    #[test]
    fn the_films_budget_follows_the_solves_and_comes_back_when_one_runs_out() {
        use super::next_budget;
        assert_eq!(next_budget(128, 128, false, 9), 22);
        assert_eq!(next_budget(22, 128, false, 1), 8);
        assert_eq!(next_budget(22, 128, false, 94), 128);
        assert_eq!(next_budget(22, 128, true, 9), 128);
        assert_eq!(next_budget(128, 128, true, 128), 128);
        assert_eq!(next_budget(5, 5, false, 1), 5);
        assert_eq!(next_budget(5, 5, true, 5), 5);
    }
}
