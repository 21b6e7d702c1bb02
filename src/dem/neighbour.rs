//! Neighbour search: a cell list builds a half Verlet list (pairs i < j) with a skin, stored
//! as CSR (the pairs of bead i are contiguous and sorted by j), plus the reverse index (for
//! each bead, the pairs in which it is the j side) so that forces are gathered without write
//! conflicts. The list is rebuilt only when some bead has moved more than half the skin since
//! the last build; per-pair tangential history is carried over to the new list.

use glam::DVec3;
use rayon::prelude::*;

/// Beads per parallel task. Fixed, so that results do not depend on the thread count.
pub const CHUNK: usize = 256;

/// Splits `s` into consecutive pieces of the given sizes (a chunk's share of a per-pair array).
pub(crate) fn split_mut<T>(mut s: &mut [T], sizes: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for n in sizes {
        let (a, b) = std::mem::take(&mut s).split_at_mut(n);
        out.push(a);
        s = b;
    }
    out
}

#[derive(Clone, Debug, Default)]
pub struct NeighbourList {
    /// `start[i]..start[i+1]` are the pairs of bead i (as the lower index).
    pub start: Vec<usize>,
    /// Partner j of each pair.
    pub j: Vec<u32>,
    /// `rstart[j]..rstart[j+1]` index `rpair`: the pairs whose partner is j, by ascending i.
    pub rstart: Vec<usize>,
    pub rpair: Vec<u32>,
    /// Tangential spring displacement per pair (empty without friction).
    pub hist: Vec<DVec3>,
    /// Positions at the last build.
    x_build: Vec<DVec3>,
    /// Pairs are listed when r < (a_i + a_j)(1 + range_factor) + skin.
    pub range_factor: f64,
    pub skin: f64,
    pub builds: u64,
}

impl NeighbourList {
    pub fn new(range_factor: f64, skin: f64) -> Self {
        Self {
            range_factor,
            skin,
            ..Default::default()
        }
    }

    pub fn pairs(&self) -> usize {
        self.j.len()
    }

    /// Positions at the last build (the rebuild test measures displacements from them).
    pub fn positions_at_build(&self) -> &[DVec3] {
        &self.x_build
    }

    /// Rebuilds the list for positions `x` and radii `radius`; keeps the tangential history of
    /// pairs present before and after when `friction` is set.
    pub fn build(&mut self, x: &[DVec3], radius: &[f64], friction: bool) {
        let n = x.len();
        self.builds += 1;
        let a_max = radius.iter().copied().fold(0.0, f64::max);
        let cell = (2.0 * a_max * (1.0 + self.range_factor) + self.skin).max(1e-12);
        let grid = Grid::new(x, cell);
        let (cell_start, cell_beads) = grid.bin(x);

        let rf = 1.0 + self.range_factor;
        let skin = self.skin;
        let chunks: Vec<(Vec<usize>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let (i0, i1) = (c * CHUNK, ((c + 1) * CHUNK).min(n));
                let mut counts = Vec::with_capacity(i1 - i0);
                let mut js = Vec::with_capacity((i1 - i0) * 8);
                for i in i0..i1 {
                    let before = js.len();
                    let (cx, cy, cz) = grid.coords(x[i]);
                    for dz in -1i64..=1 {
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                let Some(id) = grid.index(cx + dx, cy + dy, cz + dz) else {
                                    continue;
                                };
                                for &j in &cell_beads[cell_start[id]..cell_start[id + 1]] {
                                    let j = j as usize;
                                    if j <= i {
                                        continue;
                                    }
                                    let reach = (radius[i] + radius[j]) * rf + skin;
                                    if (x[i] - x[j]).length_squared() < reach * reach {
                                        js.push(j as u32);
                                    }
                                }
                            }
                        }
                    }
                    js[before..].sort_unstable();
                    counts.push(js.len() - before);
                }
                (counts, js)
            })
            .collect();

        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        let mut jlist = Vec::with_capacity(chunks.iter().map(|c| c.1.len()).sum());
        for (counts, js) in &chunks {
            for &c in counts {
                start.push(start.last().unwrap() + c);
            }
            jlist.extend_from_slice(js);
        }

        let hist = if friction {
            self.carry_history(&start, &jlist, n)
        } else {
            Vec::new()
        };

        // Reverse index by counting sort on j; pairs are visited in ascending (i, j) order.
        let mut rstart = vec![0usize; n + 1];
        for &j in &jlist {
            rstart[j as usize + 1] += 1;
        }
        for k in 0..n {
            rstart[k + 1] += rstart[k];
        }
        let mut fill = rstart.clone();
        let mut rpair = vec![0u32; jlist.len()];
        for (k, &j) in jlist.iter().enumerate() {
            rpair[fill[j as usize]] = k as u32;
            fill[j as usize] += 1;
        }

        self.start = start;
        self.j = jlist;
        self.rstart = rstart;
        self.rpair = rpair;
        self.hist = hist;
        self.x_build.clear();
        self.x_build.extend_from_slice(x);
    }

    /// History for the new list: merge of the old and new sorted partner lists of each bead.
    fn carry_history(&self, start: &[usize], jlist: &[u32], n: usize) -> Vec<DVec3> {
        let mut hist = vec![DVec3::ZERO; jlist.len()];
        if self.start.len() != n + 1 || self.hist.len() != self.j.len() {
            return hist;
        }
        for i in 0..n {
            let old = self.start[i]..self.start[i + 1];
            let mut o = old.start;
            for k in start[i]..start[i + 1] {
                while o < old.end && self.j[o] < jlist[k] {
                    o += 1;
                }
                if o < old.end && self.j[o] == jlist[k] {
                    hist[k] = self.hist[o];
                }
            }
        }
        hist
    }

    /// Sets the history of the listed pair (i, j), i < j; false if not listed or no history.
    pub fn set_history(&mut self, i: usize, j: usize, u: DVec3) -> bool {
        let r = self.start[i]..self.start[i + 1];
        match self.j[r.clone()].binary_search(&(j as u32)) {
            Ok(k) if !self.hist.is_empty() => {
                self.hist[r.start + k] = u;
                true
            }
            _ => false,
        }
    }

    /// Every pair with a non-zero history: (i, j, u).
    pub fn histories(&self) -> Vec<(u32, u32, DVec3)> {
        let mut out = Vec::new();
        for i in 0..self.start.len().saturating_sub(1) {
            for k in self.start[i]..self.start[i + 1] {
                if self.hist.get(k).is_some_and(|h| *h != DVec3::ZERO) {
                    out.push((i as u32, self.j[k], self.hist[k]));
                }
            }
        }
        out
    }

    /// History of the pair (i, j), i < j, if listed.
    pub fn history(&self, i: usize, j: usize) -> Option<DVec3> {
        let r = self.start[i]..self.start[i + 1];
        let k = self.j[r.clone()].binary_search(&(j as u32)).ok()?;
        self.hist.get(r.start + k).copied()
    }
}

/// A uniform grid over the bounding box of the beads.
struct Grid {
    origin: DVec3,
    inv_cell: f64,
    dims: [i64; 3],
}

impl Grid {
    fn new(x: &[DVec3], cell: f64) -> Self {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for p in x {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if x.is_empty() {
            lo = DVec3::ZERO;
            hi = DVec3::ZERO;
        }
        // Keep the cell count near the bead count when beads are spread out.
        let mut cell = cell;
        let ext = hi - lo;
        let limit = (8 * x.len().max(1)) as f64 + 27.0;
        loop {
            let d = (ext / cell).floor() + DVec3::ONE;
            if d.x * d.y * d.z <= limit {
                break;
            }
            cell *= 1.5;
        }
        let d = (ext / cell).floor() + DVec3::ONE;
        Self {
            origin: lo,
            inv_cell: 1.0 / cell,
            dims: [d.x as i64, d.y as i64, d.z as i64],
        }
    }

    #[inline]
    fn coords(&self, p: DVec3) -> (i64, i64, i64) {
        let c = (p - self.origin) * self.inv_cell;
        (
            (c.x as i64).clamp(0, self.dims[0] - 1),
            (c.y as i64).clamp(0, self.dims[1] - 1),
            (c.z as i64).clamp(0, self.dims[2] - 1),
        )
    }

    #[inline]
    fn index(&self, x: i64, y: i64, z: i64) -> Option<usize> {
        let [nx, ny, nz] = self.dims;
        if x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz {
            return None;
        }
        Some(((z * ny + y) * nx + x) as usize)
    }

    /// Counting sort of the beads into cells: (cell start offsets, bead ids by cell).
    fn bin(&self, x: &[DVec3]) -> (Vec<usize>, Vec<u32>) {
        let ncell = (self.dims[0] * self.dims[1] * self.dims[2]) as usize;
        let ids: Vec<usize> = x
            .iter()
            .map(|p| {
                let (a, b, c) = self.coords(*p);
                self.index(a, b, c).unwrap()
            })
            .collect();
        let mut start = vec![0usize; ncell + 1];
        for &c in &ids {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut beads = vec![0u32; x.len()];
        for (i, &c) in ids.iter().enumerate() {
            beads[fill[c]] = i as u32;
            fill[c] += 1;
        }
        (start, beads)
    }
}

/// All pairs closer than `(a_i + a_j) · factor` by brute force (for checks and tests).
pub fn close_pairs_bruteforce(x: &[DVec3], radius: &[f64], factor: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let r = (radius[i] + radius[j]) * factor;
            if (x[i] - x[j]).length_squared() < r * r {
                out.push((i, j));
            }
        }
    }
    out
}
