//! Checkpoint files: the complete dynamic state of a world (positions, velocities, spins,
//! forces, contact history, the stirrer angle, the energy ledger), so that a run started from
//! one continues bit for bit where the saved world stood.
//!
//! Layout (little endian): the magic `BEADMILL` and a format version (u32), a fingerprint of
//! what must match to load it (bead count, each bead's diameter and mass by id, the walls), then
//! the state arrays in the world's storage order, the id of the bead in each slot, and whether
//! the world renumbers its beads at list builds, and each bead's skin at the last list build
//! (none where the scene gives every bead one skin). A checkpoint is only loaded into a world with
//! the same beads and walls; the effects, the drive and the time step may differ (a sweep
//! starts every point from one fill).

use crate::dem::{DynamicState, EnergyLedger, World};
use crate::output::AtomicFile;
use glam::DVec3;
use std::io::{self, BufReader, Read, Write};
use std::path::Path;

const MAGIC: &[u8; 8] = b"BEADMILL";
const VERSION: u32 = 4;
/// Format 3 lacks the beads' skins at the last list build (rebuilt from their speeds).
const VERSION_3: u32 = 3;
/// Format 2 lacks the bead ids of the slots (its arrays are in id order).
const VERSION_2: u32 = 2;
/// Format 1 lacks the ledger's squeeze and rolling parts of the lubrication (read as zero:
/// their increments over a run started from it are exact, their totals count from there).
const VERSION_1: u32 = 1;

/// A checkpoint that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io { path: String, source: io::Error },
    #[error("{path}: not a beadmill checkpoint")]
    NotACheckpoint { path: String },
    #[error(
        "{path}: checkpoint format {found}, this beadmill reads formats {VERSION_1} to {VERSION}"
    )]
    Version { path: String, found: u32 },
    #[error("{path}: made for another scene: {what}")]
    Incompatible { path: String, what: String },
}

/// A fingerprint of the walls: their debug description, hashed (FNV-1a).
fn walls_hash(world: &World) -> u64 {
    let text = format!("{:?}", world.walls);
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

struct Out<W: Write>(W);

impl<W: Write> Out<W> {
    fn u64(&mut self, v: u64) -> io::Result<()> {
        self.0.write_all(&v.to_le_bytes())
    }
    fn f64(&mut self, v: f64) -> io::Result<()> {
        self.0.write_all(&v.to_le_bytes())
    }
    fn vecs(&mut self, v: &[DVec3]) -> io::Result<()> {
        self.u64(v.len() as u64)?;
        for p in v {
            for c in p.to_array() {
                self.f64(c)?;
            }
        }
        Ok(())
    }
}

struct In<R: Read>(R);

impl<R: Read> In<R> {
    fn u64(&mut self) -> io::Result<u64> {
        let mut b = [0u8; 8];
        self.0.read_exact(&mut b)?;
        Ok(u64::from_le_bytes(b))
    }
    fn f64(&mut self) -> io::Result<f64> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn v3(&mut self) -> io::Result<DVec3> {
        Ok(DVec3::new(self.f64()?, self.f64()?, self.f64()?))
    }
    fn vecs(&mut self, limit: usize) -> io::Result<Vec<DVec3>> {
        let n = self.u64()? as usize;
        if n > limit {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "array longer than the checkpoint allows",
            ));
        }
        (0..n).map(|_| self.v3()).collect()
    }
}

/// Writes the world's state to `path` atomically.
pub fn save(world: &World, path: &Path) -> Result<(), CheckpointError> {
    let io_err = |source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut file = AtomicFile::create(path).map_err(io_err)?;
    write(world, &mut file).map_err(io_err)?;
    file.commit().map_err(io_err)
}

fn write(world: &World, w: &mut impl Write) -> io::Result<()> {
    let s = world.dynamic_state();
    w.write_all(MAGIC)?;
    w.write_all(&VERSION.to_le_bytes())?;
    let mut o = Out(w);
    let b = &world.beads;
    o.u64(b.len() as u64)?;
    for id in 0..b.len() {
        let k = world.slot_of(id);
        o.f64(b.radius[k])?;
        o.f64(b.mass[k])?;
    }
    o.u64(world.walls.len() as u64)?;
    o.u64(walls_hash(world))?;
    o.f64(s.time)?;
    o.u64(s.steps)?;
    o.f64(s.angle)?;
    o.f64(s.omega)?;
    for e in s.energy.to_array() {
        o.f64(e)?;
    }
    o.f64(s.elastic)?;
    for v in [&s.x, &s.v, &s.w, &s.f, &s.t, &s.v_end, &s.w_end, &s.x_build] {
        o.vecs(v)?;
    }
    o.u64(s.pair_history.len() as u64)?;
    for (i, j, u) in &s.pair_history {
        o.u64(*i as u64)?;
        o.u64(*j as u64)?;
        for c in u.to_array() {
            o.f64(c)?;
        }
    }
    o.vecs(&s.wall_history)?;
    o.u64(s.id.len() as u64)?;
    for &id in &s.id {
        o.u64(id as u64)?;
    }
    o.u64(s.reorders as u64)?;
    o.u64(s.list_skins.len() as u64)?;
    for &skin in &s.list_skins {
        o.f64(skin)?;
    }
    o.0.flush()
}

/// Loads `path` into `world`, which must have been built from a scene with the same beads
/// and walls.
pub fn load(world: &mut World, path: &Path) -> Result<(), CheckpointError> {
    let p = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| CheckpointError::Io {
        path: p.clone(),
        source,
    })?;
    let mut r = BufReader::new(file);
    let mut magic = [0u8; 8];
    if r.read_exact(&mut magic).is_err() || &magic != MAGIC {
        return Err(CheckpointError::NotACheckpoint { path: p });
    }
    let mut ver = [0u8; 4];
    r.read_exact(&mut ver)
        .map_err(|_| CheckpointError::NotACheckpoint { path: p.clone() })?;
    let found = u32::from_le_bytes(ver);
    if ![VERSION_1, VERSION_2, VERSION_3, VERSION].contains(&found) {
        return Err(CheckpointError::Version { path: p, found });
    }
    let incompatible = |what: String| CheckpointError::Incompatible {
        path: p.clone(),
        what,
    };
    let truncated = |e: io::Error| CheckpointError::Io {
        path: p.clone(),
        source: e,
    };
    let mut i = In(r);
    let n = i.u64().map_err(truncated)? as usize;
    let b = &world.beads;
    if n != b.len() {
        return Err(incompatible(format!(
            "it holds {n} beads, this scene has {}",
            b.len()
        )));
    }
    for id in 0..n {
        let (a, m) = (i.f64().map_err(truncated)?, i.f64().map_err(truncated)?);
        let k = world.slot_of(id);
        if a != b.radius[k] || m != b.mass[k] {
            return Err(incompatible(format!(
                "bead {id} has diameter {:.6e} m and mass {m:.6e} kg there, {:.6e} m and {:.6e} kg here \
                 (another seed, size range or density?)",
                2.0 * a,
                2.0 * b.radius[k],
                b.mass[k]
            )));
        }
    }
    let nw = i.u64().map_err(truncated)? as usize;
    let hash = i.u64().map_err(truncated)?;
    if nw != world.walls.len() || hash != walls_hash(world) {
        return Err(incompatible(format!(
            "its walls differ ({nw} walls there, {} here, or another geometry or scale)",
            world.walls.len()
        )));
    }
    let mut s = DynamicState {
        time: i.f64().map_err(truncated)?,
        steps: i.u64().map_err(truncated)?,
        angle: i.f64().map_err(truncated)?,
        omega: i.f64().map_err(truncated)?,
        ..Default::default()
    };
    let ledger = if found == VERSION_1 { 4 } else { 6 };
    let mut energy = [0.0; 6];
    for e in &mut energy[..ledger] {
        *e = i.f64().map_err(truncated)?;
    }
    s.energy = EnergyLedger::from_array(energy);
    s.elastic = i.f64().map_err(truncated)?;
    for v in [
        &mut s.x,
        &mut s.v,
        &mut s.w,
        &mut s.f,
        &mut s.t,
        &mut s.v_end,
        &mut s.w_end,
        &mut s.x_build,
    ] {
        *v = i.vecs(n).map_err(truncated)?;
    }
    let nh = i.u64().map_err(truncated)? as usize;
    if nh > 64 * n {
        return Err(incompatible("implausibly many contact histories".into()));
    }
    for _ in 0..nh {
        let (a, c) = (i.u64().map_err(truncated)?, i.u64().map_err(truncated)?);
        if a as usize >= n || c as usize >= n {
            return Err(incompatible(format!(
                "contact history names slot {} of {n}",
                a.max(c)
            )));
        }
        s.pair_history
            .push((a as u32, c as u32, i.v3().map_err(truncated)?));
    }
    s.wall_history = i.vecs(n * nw.max(1)).map_err(truncated)?;
    if found >= VERSION_3 {
        if i.u64().map_err(truncated)? as usize != n {
            return Err(incompatible(
                "its bead ids do not match its bead count".into(),
            ));
        }
        s.id = (0..n)
            .map(|_| i.u64().map(|v| v.min(u32::MAX as u64) as u32))
            .collect::<io::Result<_>>()
            .map_err(truncated)?;
        s.reorders = i.u64().map_err(truncated)? != 0;
    }
    if found >= VERSION {
        let ns = i.u64().map_err(truncated)? as usize;
        if ns != 0 && ns != n {
            return Err(incompatible(format!(
                "it holds list skins for {ns} beads, not {n}"
            )));
        }
        s.list_skins = (0..ns)
            .map(|_| i.f64())
            .collect::<io::Result<_>>()
            .map_err(truncated)?;
    }
    world.restore(s).map_err(|e| incompatible(e.to_string()))
}
