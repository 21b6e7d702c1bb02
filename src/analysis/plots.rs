//! SVG plots of the analysis, in the manner of the paper's figures: the share of energy by
//! collision mode as a stacked bar (Fig. 9), the collision frequency of the nine regions as a
//! heat map with each region's mode split (Figs. 8 and 10), and the coarse-grained speed and
//! spin on the slab (Fig. 11).

use super::coarse::{Field, Slab};
use super::regions::NAMES;
use super::typology::MODES;
use super::Results;
use crate::plot::{colour_bar, colour_hex, esc, short};

/// Colours of the four modes (impact, torsion, shearing, rolling).
pub const MODE_COLOURS: [&str; 4] = ["#d62728", "#ff7f0e", "#1f77b4", "#2ca02c"];

fn header(w: f64, h: f64) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"13\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    )
}

/// A vertical stacked bar of shares (bottom to top in mode order) at x, over [top, top + h].
fn stacked_bar(x: f64, top: f64, w: f64, h: f64, shares: &[f64; 4]) -> String {
    let mut s = String::new();
    let mut y = top + h;
    for m in 0..4 {
        let hh = shares[m].max(0.0) * h;
        y -= hh;
        if hh > 0.0 {
            s += &format!(
                "<rect x=\"{x:.1}\" y=\"{y:.2}\" width=\"{w:.1}\" height=\"{hh:.2}\" fill=\"{}\"/>\n",
                MODE_COLOURS[m]
            );
        }
    }
    s + &format!("<rect x=\"{x:.1}\" y=\"{top:.1}\" width=\"{w:.1}\" height=\"{h:.1}\" fill=\"none\" stroke=\"black\"/>\n")
}

fn legend(x: f64, y: f64) -> String {
    let mut s = String::new();
    for m in (0..4).rev() {
        let yy = y + 22.0 * (3 - m) as f64;
        s += &format!(
            "<rect x=\"{x:.1}\" y=\"{:.1}\" width=\"14\" height=\"14\" fill=\"{}\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\">{}</text>\n",
            yy - 11.0,
            MODE_COLOURS[m],
            x + 20.0,
            yy,
            MODES[m]
        );
    }
    s
}

/// Fig. 9, twice: the % of the collisions' onset energy per mode (the paper's quantity), and
/// beside it the % of the dissipated power each mode's mechanisms took, labelled with the total.
pub fn modes_svg(r: &Results) -> String {
    let (w, h, left, top, ph) = (560.0, 440.0, 70.0, 56.0, 320.0);
    let mut s = header(w, h);
    for k in 0..=4 {
        let y = top + ph - ph * k as f64 / 4.0;
        s += &format!(
            "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{left}\" y2=\"{y:.1}\" stroke=\"black\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
            left - 5.0,
            left - 8.0,
            y + 4.0,
            25 * k
        );
    }
    s += &format!(
        "<text transform=\"translate(22 {:.1}) rotate(-90)\" text-anchor=\"middle\">%</text>\n",
        top + ph / 2.0
    );
    let energy: [f64; 4] = std::array::from_fn(|m| r.modes[m].share);
    let dissipated: Option<[f64; 4]> = r
        .modes
        .iter()
        .map(|m| m.dissipated_share)
        .collect::<Option<Vec<f64>>>()
        .map(|v| std::array::from_fn(|m| v[m].max(0.0)));
    let power = r
        .dissipated_power_W
        .map_or("n/a".to_string(), |p| format!("{} W", short(p)));
    let bars = [
        (
            "collision energy",
            Some(energy),
            format!("{} collisions", r.collisions),
        ),
        ("dissipated", dissipated, power),
    ];
    for (b, (title, shares, label)) in bars.iter().enumerate() {
        let bx = left + 30.0 + 130.0 * b as f64;
        for (k, text) in [(-30.0, title.to_string()), (-14.0, label.clone())] {
            s += &format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
                bx + 45.0,
                top + k,
                esc(&text)
            );
        }
        let Some(shares) = shares else { continue };
        s += &stacked_bar(bx, top, 90.0, ph, shares);
        let mut y = top + ph;
        for share in &shares[..4] {
            let hh = share * ph;
            y -= hh;
            if hh > 14.0 {
                s += &format!(
                    "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" fill=\"white\">{:.1}%</text>\n",
                    bx + 45.0,
                    y + hh / 2.0 + 4.0,
                    100.0 * share
                );
            }
        }
    }
    s += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">t = {} … {} s</text>\n",
        left + 160.0,
        top + ph + 24.0,
        short(r.span[0]),
        short(r.span[1])
    );
    s += &legend(left + 300.0, top + 40.0);
    s + "</svg>\n"
}

/// Figs. 8 and 10: rows are the rings (3 outer at the top), columns the thirds (B, C, F). Each
/// cell's colour is its % of the collisions; beside the number, a bar of its mode split.
pub fn regions_svg(r: &Results) -> String {
    let rows = r.regions.as_deref().unwrap_or(&[]);
    let (cw, ch, left, top) = (150.0, 90.0, 70.0, 50.0);
    let (w, h) = (left + 3.0 * cw + 200.0, top + 3.0 * ch + 70.0);
    let mut s = header(w, h);
    let max = rows.iter().map(|x| x.percent).fold(0.0, f64::max).max(1e-9);
    for (k, row) in rows.iter().enumerate() {
        let (ring, third) = (k / 3, k % 3);
        let x = left + third as f64 * cw;
        let y = top + (2 - ring) as f64 * ch;
        let t = row.percent / max;
        let ink = if t > 0.6 { "black" } else { "white" };
        s += &format!(
            "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cw}\" height=\"{ch}\" fill=\"{}\" stroke=\"white\" stroke-width=\"2\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" fill=\"{ink}\" font-weight=\"bold\">{}</text>\
             <text x=\"{:.1}\" y=\"{:.1}\" fill=\"{ink}\" font-size=\"18\">{:.1}%</text>\n",
            colour_hex(t),
            x + 8.0,
            y + 18.0,
            NAMES[k],
            x + 8.0,
            y + 52.0,
            row.percent
        );
        s += &stacked_bar(x + cw - 30.0, y + 8.0, 18.0, ch - 16.0, &row.share);
    }
    for (c, name) in ["B (back, motor side)", "C (centre)", "F (front)"]
        .iter()
        .enumerate()
    {
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{name}</text>\n",
            left + (c as f64 + 0.5) * cw,
            top + 3.0 * ch + 20.0
        );
    }
    for ring in 0..3 {
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">ring {}</text>\n",
            left - 8.0,
            top + (2 - ring) as f64 * ch + ch / 2.0 + 4.0,
            ring + 1
        );
    }
    s += &format!(
        "<text x=\"{left}\" y=\"28\">% of the collisions per region (bars: onset energy by mode)</text>\n"
    );
    s += &legend(left + 3.0 * cw + 30.0, top + 20.0);
    s + "</svg>\n"
}

/// Fig. 11: speed and spin magnitude on the slab, masked where the solid fraction is under 5%.
pub fn coarse_svgs(slab: &Slab, f: &Field, density: f64) -> Vec<(String, String)> {
    let [nu, nv] = slab.dims();
    let axes = ["x", "y", "z"];
    let [au, av] = slab.plane_axes();
    let mut out = Vec::new();
    for (name, label, unit, get) in [
        ("coarse_speed.svg", "translational speed |V|", "m/s", 0usize),
        ("coarse_spin.svg", "rotational speed |Ω|", "rad/s", 1),
    ] {
        let value = |k: usize| {
            if get == 0 {
                f.velocity(k).length()
            } else {
                f.spin(k).length()
            }
        };
        let filled = |k: usize| f.rho[k] / density >= 0.05;
        let hi = (0..nu * nv)
            .filter(|&k| filled(k))
            .map(value)
            .fold(0.0, f64::max)
            .max(1e-12);
        let px = (420.0 / nu.max(nv) as f64).floor().max(1.0);
        let (left, top) = (60.0, 50.0);
        let (pw, ph) = (px * nu as f64, px * nv as f64);
        let mut s = header(left + pw + 150.0, top + ph + 60.0);
        s += &format!(
            "<rect x=\"{left}\" y=\"{top}\" width=\"{pw}\" height=\"{ph}\" fill=\"#eeeeee\"/>\n"
        );
        for iu in 0..nu {
            for iv in 0..nv {
                let k = iu * nv + iv;
                if filled(k) {
                    // Second in-plane axis upwards.
                    s += &format!(
                        "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.2}\" height=\"{:.2}\" fill=\"{}\"/>\n",
                        left + iu as f64 * px,
                        top + ph - (iv + 1) as f64 * px,
                        px + 0.3,
                        px + 0.3,
                        colour_hex(value(k) / hi)
                    );
                }
            }
        }
        s += &format!(
            "<text x=\"{left}\" y=\"22\">{}, slab {} = {} … {} mm</text>\n",
            esc(label),
            axes[slab.axis],
            short(1e3 * (slab.at - 0.5 * slab.thickness)),
            short(1e3 * (slab.at + 0.5 * slab.thickness)),
        );
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{} (mm)</text>\
             <text transform=\"translate(20 {:.1}) rotate(-90)\" text-anchor=\"middle\">{} (mm)</text>\n",
            left + pw / 2.0,
            top + ph + 35.0,
            axes[au],
            top + ph / 2.0,
            axes[av]
        );
        for (k, v) in [(0usize, slab.lo[0]), (nu - 1, slab.hi[0])] {
            s += &format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
                left + (k as f64 + 0.5) * px,
                top + ph + 16.0,
                short(1e3 * v)
            );
        }
        for (k, v) in [(0usize, slab.lo[1]), (nv - 1, slab.hi[1])] {
            s += &format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
                left - 4.0,
                top + ph - (k as f64 + 0.5) * px + 4.0,
                short(1e3 * v)
            );
        }
        s += &colour_bar(
            left + pw + 20.0,
            top,
            18.0,
            ph,
            0.0,
            hi,
            &format!("{label} ({unit})"),
        );
        out.push((name.to_string(), s + "</svg>\n"));
    }
    out
}

/// The coarse-grained speed and spin maps as RGBA images (second in-plane axis up), with
/// empty nodes (solid fraction under 5%) transparent: (name, pixels, [width, height]).
pub fn coarse_rgba(slab: &Slab, f: &Field, density: f64) -> Vec<(String, Vec<u8>, [u32; 2])> {
    [("coarse_speed", false), ("coarse_spin", true)]
        .into_iter()
        .map(|(name, spin)| {
            let (px, size, _) = field_rgba(slab, f, density, spin);
            (name.to_string(), px, size)
        })
        .collect()
}

/// One coarse-grained map as RGBA (8-bit sRGB, laid out as [`coarse::image`]), coloured from
/// 0 to its largest value, which comes back with it; empty nodes are transparent. `spin`: the
/// rotational field (rad/s) instead of the speed (m/s).
///
/// [`coarse::image`]: crate::analysis::coarse::image
pub fn field_rgba(slab: &Slab, f: &Field, density: f64, spin: bool) -> (Vec<u8>, [u32; 2], f64) {
    let (values, [nu, nv]) = crate::analysis::coarse::image(slab, f, density, spin);
    let hi = values
        .iter()
        .flatten()
        .fold(0.0, |a: f64, &b| a.max(b))
        .max(1e-12);
    let px = values
        .iter()
        .flat_map(|v| match v {
            Some(v) => {
                let [r, g, b] = crate::plot::colour(v / hi);
                [r, g, b, 255]
            }
            None => [0; 4],
        })
        .collect();
    (px, [nu as u32, nv as u32], hi)
}
