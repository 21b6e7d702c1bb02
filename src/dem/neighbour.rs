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
    /// Each bead's skin at the last build, squared half of it: the list stays valid while
    /// every bead is within this of its position then.
    half_skin2: Vec<f64>,
    /// Pairs are listed when r < (a_i + a_j)(1 + range_factor) + (s_i + s_j) / 2, with s_i
    /// bead i's entry in `skins` or, where `skins` is empty, `skin` for every bead (summed as
    /// the two beads' halves, [`NeighbourList::half_reaches`]).
    pub range_factor: f64,
    pub skin: f64,
    /// The skin of each bead for the next build, in the order of the positions it is given
    /// (empty: `skin` for all).
    pub skins: Vec<f64>,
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

    /// The mean distance in the arrays between the two beads of a listed pair, as they are
    /// numbered now or, with `renumbered` (`renumbered[slot]`: another slot), as that would
    /// number them.
    pub fn mean_index_gap(&self, renumbered: Option<&[u32]>) -> f64 {
        let n = self.start.len().saturating_sub(1);
        let slot = |k: usize| renumbered.map_or(k as u64, |r| r[k] as u64);
        let sum: u64 = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut s = 0u64;
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    for &j in &self.j[self.start[i]..self.start[i + 1]] {
                        s += slot(i).abs_diff(slot(j as usize));
                    }
                }
                s
            })
            .sum();
        sum as f64 / self.pairs().max(1) as f64
    }

    /// Positions at the last build (the rebuild test measures displacements from them).
    pub fn positions_at_build(&self) -> &[DVec3] {
        &self.x_build
    }

    /// Each bead's squared half skin at the last build: the list is stale once some bead has
    /// moved farther than that from its position then.
    pub fn half_skins_squared(&self) -> &[f64] {
        &self.half_skin2
    }

    /// The skin of every bead of the next build, one per bead.
    fn bead_skins(&self, n: usize) -> Vec<f64> {
        if self.skins.len() == n {
            self.skins.clone()
        } else {
            vec![self.skin; n]
        }
    }

    /// Each bead's half of a pair's reach, a·(1 + range) + s/2 for its radius and skin: a pair
    /// is listed when its beads are closer than the sum of their halves (for beads of one size
    /// and one skin, 2a(1 + range) + s to the last bit, since doubling is exact).
    fn half_reaches(&self, radius: &[f64], skins: &[f64]) -> Vec<f64> {
        let rf = 1.0 + self.range_factor;
        radius
            .par_iter()
            .zip(skins)
            .map(|(a, s)| a * rf + 0.5 * s)
            .collect()
    }

    /// The largest skin of the next build.
    fn max_skin(&self) -> f64 {
        self.skins.iter().copied().fold(self.skin, f64::max)
    }

    /// The grid of a build in any order: cells no smaller than the largest reach.
    fn grid(&self, x: &[DVec3], radius: &[f64]) -> Grid {
        let a_max = radius.iter().copied().fold(0.0, f64::max);
        let cell = (2.0 * a_max * (1.0 + self.range_factor) + self.max_skin()).max(1e-12);
        Grid::new(x, cell)
    }

    /// The skin of the common beads of the next build: the skin that at least
    /// 1 − [`WIDE_SHARE`] of the beads' skins are within (the upper edge of the histogram's bin
    /// that reaches that share), so that the few beads whose skins their speeds have grown
    /// wider do not widen every bead's cells.
    fn common_skin(&self) -> f64 {
        let (lo, hi) = self
            .skins
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &s| {
                (lo.min(s), hi.max(s))
            });
        if lo >= hi {
            return self.max_skin();
        }
        const BINS: usize = 64;
        let width = (hi - lo) / BINS as f64;
        let mut count = [0usize; BINS];
        for &s in &self.skins {
            count[(((s - lo) / width) as usize).min(BINS - 1)] += 1;
        }
        let want = self.skins.len() - (self.skins.len() as f64 * WIDE_SHARE) as usize;
        let mut seen = 0;
        for (b, c) in count.iter().enumerate() {
            seen += c;
            if seen >= want {
                return if b + 1 == BINS {
                    hi
                } else {
                    lo + (b + 1) as f64 * width
                };
            }
        }
        hi
    }

    /// The half reach h_c of the common beads: a bead's half of a pair's reach is at most h_c
    /// for the largest radius with the common skin ([`NeighbourList::common_skin`]), and the
    /// grid of a build in the cells' order has cells 2 h_c wide, so that two beads within it
    /// that are not in neighbouring cells are beyond each other's reach.
    fn common_half_reach(&self, radius: &[f64]) -> f64 {
        let a_max = radius.iter().copied().fold(0.0, f64::max);
        a_max * (1.0 + self.range_factor) + 0.5 * self.common_skin()
    }

    /// The grid of a build in the cells' order, for half reach `hc`.
    fn common_grid(x: &[DVec3], hc: f64) -> Grid {
        Grid::new(x, (2.0 * hc).max(1e-12))
    }

    /// The order that puts the beads into the cells of the next build: `order[k]` is the slot
    /// of the bead that goes to slot k, by cell (slab by slab, and in a slab by z, then y, then
    /// x: [`Grid`]) and by slot within a cell, so that beads that stay in their cell keep their
    /// order. Beads stored so are what
    /// [`NeighbourList::build_sorted`] takes.
    pub fn cell_order(&self, x: &[DVec3], radius: &[f64]) -> Vec<u32> {
        Self::common_grid(x, self.common_half_reach(radius))
            .bin(x)
            .1
    }

    /// Rebuilds the list for positions `x` and radii `radius` in any order; keeps the
    /// tangential history of pairs present before and after when `friction` is set.
    pub fn build(&mut self, x: &[DVec3], radius: &[f64], friction: bool) {
        let n = x.len();
        self.builds += 1;
        let grid = self.grid(x, radius);
        let (cell_start, cell_beads) = grid.bin(x);

        let skins = self.bead_skins(n);
        let half = self.half_reaches(radius, &skins);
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
                                    let reach = half[i] + half[j];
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

        self.finish(x, &skins, &chunks, friction, |old, start, jlist| {
            old.carry_history(start, jlist, n)
        });
    }

    /// Rebuilds the list for beads stored in the order of [`NeighbourList::cell_order`], just
    /// renumbered by it (`order[k]`: the slot bead k had at the last build). The beads of each
    /// cell are then contiguous, and so are those of three cells in a row of a slab: each bead
    /// scans five contiguous ranges (the rest of its row, the row above, the three rows of the
    /// layer above, each within its slab) and, in the last column of a slab, the nine cells
    /// beside it in the next slab; these hold every pair (i, j > i) once, in ascending j.
    pub fn build_sorted(&mut self, x: &[DVec3], radius: &[f64], friction: bool, order: &[u32]) {
        let n = x.len();
        self.builds += 1;
        let hc = self.common_half_reach(radius);
        let grid = Self::common_grid(x, hc);
        let cells: Vec<usize> = x.par_iter().map(|p| grid.cell(*p)).collect();
        debug_assert!(
            cells.windows(2).all(|c| c[0] <= c[1]),
            "beads not in cell order"
        );
        let ncell = grid.cells();
        let mut cell_start = vec![0usize; ncell + 1];
        for &c in &cells {
            cell_start[c + 1] += 1;
        }
        for c in 0..ncell {
            cell_start[c + 1] += cell_start[c];
        }
        let [nx, ny, nz] = grid.dims;
        let skins = self.bead_skins(n);
        let half = self.half_reaches(radius, &skins);
        // The pairs of the wide beads, whose half reach is beyond the common one: each
        // searches the cells around it as far as its reach with the widest partner, both ways,
        // for every partner but the wide ones before it, which found the pair.
        let wide: Vec<usize> = (0..n).filter(|&i| half[i] > hc).collect();
        let h_max = half.iter().copied().fold(0.0, f64::max);
        let mut wide_pairs: Vec<(u32, u32)> = wide
            .par_iter()
            .flat_map_iter(|&w| {
                let (cx, cy, cz) = grid.coords(x[w]);
                let k = ((half[w] + h_max) * grid.inv_cell).ceil() as i64;
                let mut out = Vec::new();
                for z in (cz - k).max(0)..=(cz + k).min(nz - 1) {
                    for y in (cy - k).max(0)..=(cy + k).min(ny - 1) {
                        for c in (cx - k).max(0)..=(cx + k).min(nx - 1) {
                            let id = grid.number(c, y, z);
                            for j in cell_start[id]..cell_start[id + 1] {
                                if j == w || (j < w && half[j] > hc) {
                                    continue;
                                }
                                let reach = half[w] + half[j];
                                if (x[w] - x[j]).length_squared() < reach * reach {
                                    out.push((w.min(j) as u32, w.max(j) as u32));
                                }
                            }
                        }
                    }
                }
                out
            })
            .collect();
        wide_pairs.sort_unstable();
        // One array per coordinate, and each bead's half of a pair's reach, so that the scan
        // over the candidates runs as a vector loop; the wide beads out of its reach.
        let (px, (py, pz)): (Vec<f64>, (Vec<f64>, Vec<f64>)) = x
            .par_iter()
            .zip(&half)
            .map(|(p, &h)| {
                if h > hc {
                    (f64::INFINITY, (f64::INFINITY, f64::INFINITY))
                } else {
                    (p.x, (p.y, p.z))
                }
            })
            .unzip();
        let chunks: Vec<(Vec<usize>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let (i0, i1) = (c * CHUNK, ((c + 1) * CHUNK).min(n));
                let mut counts = Vec::with_capacity(i1 - i0);
                let mut js = Vec::with_capacity((i1 - i0) * 8);
                let mut cand: Vec<u32> = Vec::new();
                let mut within: Vec<bool> = Vec::new();
                let mut ranges: Vec<std::ops::Range<usize>> = Vec::with_capacity(14);
                let mut extra = wide_pairs.partition_point(|p| (p.0 as usize) < i0);
                for i in i0..i1 {
                    let before = js.len();
                    let (xi, hi) = (x[i], half[i]);
                    // This bead's pairs with the wide beads, ascending.
                    let e0 = extra;
                    while extra < wide_pairs.len() && wide_pairs[extra].0 as usize == i {
                        extra += 1;
                    }
                    let theirs = &wide_pairs[e0..extra];
                    if hi > hc {
                        js.extend(theirs.iter().map(|p| p.1));
                        counts.push(js.len() - before);
                        continue;
                    }
                    let (cx, cy, cz) = grid.coords(xi);
                    let slab = grid.slab(cx);
                    let (xa, xb) = ((cx - 1).max(slab.x0), (cx + 1).min(slab.x1));
                    let (ua, ub) = ((xa - slab.x0) as usize, (xb - slab.x0) as usize);
                    // The cells of columns xa..=xb in row (y, z) of this slab, contiguous.
                    let row = |y: i64, z: i64| {
                        let r = slab.row(y, z);
                        cell_start[r + ua]..cell_start[r + ub + 1]
                    };
                    // In ascending j: the rest of this row, the row above, the three rows of
                    // the layer above; then, from the slab's last column, the nine cells of
                    // the next slab's first.
                    ranges.clear();
                    ranges.push(i + 1..cell_start[slab.row(cy, cz) + ub + 1]);
                    if cy + 1 < ny {
                        ranges.push(row(cy + 1, cz));
                    }
                    if cz + 1 < nz {
                        for y in (cy - 1).max(0)..=(cy + 1).min(ny - 1) {
                            ranges.push(row(y, cz + 1));
                        }
                    }
                    if cx == slab.x1 && cx + 1 < nx {
                        let next = grid.slab(cx + 1);
                        for z in (cz - 1).max(0)..=(cz + 1).min(nz - 1) {
                            for y in (cy - 1).max(0)..=(cy + 1).min(ny - 1) {
                                let id = next.row(y, z);
                                ranges.push(cell_start[id]..cell_start[id + 1]);
                            }
                        }
                    }
                    let total: usize = ranges.iter().map(|r| r.len()).sum();
                    if cand.len() < total {
                        cand.resize(total, 0);
                        within.resize(total, false);
                    }
                    // Which candidates are within reach (a loop without branches over the
                    // coordinates, the distance squared as `DVec3::length_squared` sums it),
                    // then a branch-free compaction: every candidate is written, the count
                    // advances only for those within reach.
                    let mut m = 0;
                    for r in ranges.drain(..) {
                        let j0 = r.start;
                        let flags = &mut within[..r.len()];
                        let cols = px[r.clone()]
                            .iter()
                            .zip(&py[r.clone()])
                            .zip(&pz[r.clone()])
                            .zip(&half[r]);
                        for (f, (((xj, yj), zj), hj)) in flags.iter_mut().zip(cols) {
                            let (dx, dy, dz) = (xi.x - xj, xi.y - yj, xi.z - zj);
                            let reach = hi + hj;
                            *f = dx * dx + dy * dy + dz * dz < reach * reach;
                        }
                        for (k, &f) in flags.iter().enumerate() {
                            cand[m] = (j0 + k) as u32;
                            m += f as usize;
                        }
                    }
                    // The common partners and the wide ones, merged in ascending j.
                    let (mut a, mut b) = (cand[..m].iter().peekable(), theirs.iter().peekable());
                    while let (Some(&&ja), Some(&&(_, jb))) = (a.peek(), b.peek()) {
                        if ja < jb {
                            js.push(ja);
                            a.next();
                        } else {
                            js.push(jb);
                            b.next();
                        }
                    }
                    js.extend(a);
                    js.extend(b.map(|p| p.1));
                    counts.push(js.len() - before);
                }
                (counts, js)
            })
            .collect();
        self.finish(x, &skins, &chunks, friction, |old, start, jlist| {
            old.carry_history_renumbered(start, jlist, order)
        });
    }

    /// The per-chunk partner lists as one CSR list.
    fn concat(n: usize, chunks: &[(Vec<usize>, Vec<u32>)]) -> (Vec<usize>, Vec<u32>) {
        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        let mut jlist = Vec::with_capacity(chunks.iter().map(|c| c.1.len()).sum());
        for (counts, js) in chunks {
            for &c in counts {
                start.push(start.last().unwrap() + c);
            }
            jlist.extend_from_slice(js);
        }
        (start, jlist)
    }

    /// Stores the new list made of the chunks' partner lists, with the histories `carry` takes
    /// over from the old one (when `friction`), its reverse index and the positions and skins
    /// of the build.
    fn finish(
        &mut self,
        x: &[DVec3],
        skins: &[f64],
        chunks: &[(Vec<usize>, Vec<u32>)],
        friction: bool,
        carry: impl Fn(&Self, &[usize], &[u32]) -> Vec<DVec3>,
    ) {
        let n = x.len();
        let (start, jlist) = Self::concat(n, chunks);
        let hist = if friction {
            carry(self, &start, &jlist)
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
        self.half_skin2.clear();
        self.half_skin2.extend(skins.iter().map(|s| 0.25 * s * s));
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

    /// History for a list built after the beads were renumbered (`order[k]`: the old slot of
    /// bead k): each new pair looks its old pair up, with the displacement's sign turned when
    /// the two beads swapped sides.
    fn carry_history_renumbered(
        &self,
        start: &[usize],
        jlist: &[u32],
        order: &[u32],
    ) -> Vec<DVec3> {
        let n = order.len();
        let mut hist = vec![DVec3::ZERO; jlist.len()];
        if self.start.len() != n + 1 || self.hist.len() != self.j.len() {
            return hist;
        }
        let sizes =
            (0..n.div_ceil(CHUNK)).map(|c| start[((c + 1) * CHUNK).min(n)] - start[c * CHUNK]);
        split_mut(&mut hist, sizes)
            .into_par_iter()
            .enumerate()
            .for_each(|(c, h)| {
                let k0 = start[c * CHUNK];
                for a in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    let oa = order[a];
                    for k in start[a]..start[a + 1] {
                        let ob = order[jlist[k] as usize];
                        let (lo, hi, sign) = if oa < ob {
                            (oa, ob, 1.0)
                        } else {
                            (ob, oa, -1.0)
                        };
                        // Rows are short (four or five pairs in a dense bed): a plain scan.
                        let row = self.start[lo as usize]..self.start[lo as usize + 1];
                        if let Some(p) = self.j[row.clone()].iter().position(|&j| j >= hi) {
                            if self.j[row.start + p] == hi {
                                h[k - k0] = self.hist[row.start + p] * sign;
                            }
                        }
                    }
                }
            });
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

/// The columns x0..=x1 of a [`Grid`]'s slab, its cells numbered from `first`.
struct Slab {
    x0: i64,
    x1: i64,
    first: usize,
    width: i64,
    ny: i64,
}

impl Slab {
    /// The number of the slab's first cell in row (y, z).
    #[inline]
    fn row(&self, y: i64, z: i64) -> usize {
        self.first + ((z * self.ny + y) * self.width) as usize
    }
}

/// At most this share of the beads count as wide at a build: those whose skins are beyond
/// the common one search apart ([`NeighbourList::build_sorted`]).
const WIDE_SHARE: f64 = 0.01;

/// The width in cells of a slab of the grid ([`Grid`]). Measured on the steady full mill (74 ×
/// 31 × 31 cells; docs/performance.md): slabs 4 and 8 cells wide ran alike, 16 a little slower,
/// the whole grid as one slab 1.2× slower in the pair stage.
const SLAB: i64 = 8;

/// A uniform grid over the bounding box of the beads, its cells numbered slab by slab: the
/// grid is cut across x into slabs `slab` cells wide, and within a slab the cells go by z, then
/// y, then x. Beads stored in that order find their partners close behind them in memory: a
/// layer of a slab (its cells of one z) is what lies between a bead and the partners in the
/// layer above, a few hundred cells where a layer of the whole grid would be thousands.
struct Grid {
    origin: DVec3,
    inv_cell: f64,
    dims: [i64; 3],
    slab: i64,
}

impl Grid {
    fn new(x: &[DVec3], cell: f64) -> Self {
        // Over the finite positions only: a bead flung to infinity (or NaN) is clamped into an
        // edge cell, and the step that follows reports it as non-finite; its infinite extent
        // would leave no cell size that fits.
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for p in x.iter().filter(|p| p.is_finite()) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if !lo.cmple(hi).all() {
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
        let dims = [d.x as i64, d.y as i64, d.z as i64];
        let slab = SLAB.min(dims[0]);
        Self {
            origin: lo,
            inv_cell: 1.0 / cell,
            dims,
            slab,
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

    fn cells(&self) -> usize {
        (self.dims[0] * self.dims[1] * self.dims[2]) as usize
    }

    /// The cell of a position (clamped into the grid).
    #[inline]
    fn cell(&self, p: DVec3) -> usize {
        let (x, y, z) = self.coords(p);
        self.number(x, y, z)
    }

    /// The slab that holds column x.
    #[inline]
    fn slab(&self, x: i64) -> Slab {
        let [nx, ny, nz] = self.dims;
        let x0 = x / self.slab * self.slab;
        let x1 = (x0 + self.slab).min(nx) - 1;
        Slab {
            x0,
            x1,
            first: (x0 * ny * nz) as usize,
            width: x1 - x0 + 1,
            ny,
        }
    }

    /// The number of cell (x, y, z), within the grid.
    #[inline]
    fn number(&self, x: i64, y: i64, z: i64) -> usize {
        let slab = self.slab(x);
        slab.row(y, z) + (x - slab.x0) as usize
    }

    #[inline]
    fn index(&self, x: i64, y: i64, z: i64) -> Option<usize> {
        let [nx, ny, nz] = self.dims;
        if x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz {
            return None;
        }
        Some(self.number(x, y, z))
    }

    /// Counting sort of the beads into cells: (cell start offsets, bead ids by cell).
    fn bin(&self, x: &[DVec3]) -> (Vec<usize>, Vec<u32>) {
        let ncell = self.cells();
        let ids: Vec<usize> = x.par_iter().map(|p| self.cell(*p)).collect();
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
