//! The argument groups that several commands share.

pub use beadmill::scene::Backend;
use std::path::PathBuf;

/// The scene `beadmill run` (and every command whose scene may be left out) takes when none is
/// named.
pub const DEFAULT_SCENE: &str = "ls1-small";

/// Changes to the scene, shared by every command that builds one.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Overrides {
    /// Override a scene value by its dotted TOML path, e.g.
    /// --set effects.lubrication.viscosity=0.5 (repeatable). May add a table the scene lacks;
    /// a misspelt key is an error.
    #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
    pub set: Vec<String>,
    /// What steps the beads: `cpu` (the reference engine) or `gpu` (the wgpu compute stepper
    /// on the first adapter, `WGPU_BACKEND` honoured; `run`, `render` and `view`: films
    /// explicitly, no analysis; docs/gpu.md). The same as --set numerics.backend="gpu"; it comes after every
    /// --set.
    #[arg(long, value_enum, value_name = "ENGINE")]
    pub backend: Option<Backend>,
}

impl Overrides {
    /// The `--set` overrides with `--backend` as the last of them.
    pub fn sets(&self) -> Vec<String> {
        let mut all = self.set.clone();
        if let Some(b) = self.backend {
            all.push(format!("numerics.backend=\"{}\"", b.name()));
        }
        all
    }
}

/// The scene's size.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct Scale {
    /// Scale the scene to N beads at the same solid fraction and bead size (every length of
    /// the geometry × (N/count)^(1/3)); `--set beads.count=N` instead keeps the geometry.
    #[arg(long, value_name = "N")]
    pub beads: Option<usize>,
}

/// Progress on long work.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct Progress {
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

impl Progress {
    /// Whether to draw a bar: not asked away and stderr is a terminal.
    pub fn shown(self) -> bool {
        use std::io::IsTerminal;
        !self.quiet && std::io::stderr().is_terminal()
    }
}

/// Recording the run for the rerun viewer.
#[derive(clap::Args, Clone, Debug)]
pub struct RecordArgs {
    /// Save a rerun recording (.rrd) of the run: beads, stirrer, scalars, timings (and the
    /// analysis). Open it with `rerun FILE`.
    #[arg(long, value_name = "FILE", conflicts_with = "connect")]
    pub rrd: Option<PathBuf>,
    /// Stream the recording to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    pub connect: Option<String>,
    /// Log every K-th bead only (recordings of big mills stay small).
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub rrd_subsample: usize,
}

#[cfg(feature = "gui")]
impl RecordArgs {
    pub fn sink(&self) -> Option<beadmill::record::Sink> {
        match (&self.rrd, &self.connect) {
            (Some(p), _) => Some(beadmill::record::Sink::File(p.clone())),
            (None, Some(u)) => Some(beadmill::record::Sink::Connect(u.clone())),
            _ => None,
        }
    }
}
