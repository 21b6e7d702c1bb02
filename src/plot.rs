//! Small SVG plotting helpers shared by the sweep, the analysis and the report: round ticks,
//! a perceptual colour map, and PNG conversion through `rsvg-convert` (Debian `librsvg2-bin`).

use std::path::Path;
use std::process::{Command, Stdio};

/// Round tick step for a span: 1, 2 or 5 × 10^k giving about five ticks.
pub fn tick_step(span: f64) -> f64 {
    let raw = span.max(1e-300) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag)
}

/// Renders an SVG file to PNG with `rsvg-convert`, atomically; false if that is not possible
/// (the tool is missing or failed), in which case no PNG is left behind.
pub fn svg_to_png(svg: &Path, png: &Path) -> bool {
    let name = png
        .file_name()
        .map_or("plot".into(), |n| n.to_string_lossy());
    let tmp = png.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let ok = Command::new("rsvg-convert")
        .arg(svg)
        .arg("-o")
        .arg(&tmp)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if ok && std::fs::rename(&tmp, png).is_ok() {
        return true;
    }
    let _ = std::fs::remove_file(&tmp);
    false
}

/// Control points of the colour map (viridis, sampled at nine equal steps).
const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

/// The colour of t ∈ [0, 1] (clamped; NaN maps to the low end): dark violet to yellow.
/// The viewer, the renderer's legend and the analysis maps all use this one map.
pub fn colour(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    std::array::from_fn(|c| (a[c] as f64 + f * (b[c] as f64 - a[c] as f64)).round() as u8)
}

/// `#rrggbb` of [`colour`].
pub fn colour_hex(t: f64) -> String {
    let [r, g, b] = colour(t);
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// Escapes text for SVG.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A vertical colour bar at (x, y) of size w × h from `lo` (bottom) to `hi` (top), with its
/// label (quantity and unit) and five tick values.
pub fn colour_bar(x: f64, y: f64, w: f64, h: f64, lo: f64, hi: f64, label: &str) -> String {
    let mut s = String::new();
    let n = 64;
    for k in 0..n {
        let t = (k as f64 + 0.5) / n as f64;
        let yk = y + h - (k + 1) as f64 * h / n as f64;
        s += &format!(
            "<rect x=\"{x:.1}\" y=\"{yk:.2}\" width=\"{w:.1}\" height=\"{:.2}\" fill=\"{}\"/>\n",
            h / n as f64 + 0.3,
            colour_hex(t)
        );
    }
    s += &format!("<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{w:.1}\" height=\"{h:.1}\" fill=\"none\" stroke=\"black\"/>\n");
    for k in 0..=4 {
        let v = lo + (hi - lo) * k as f64 / 4.0;
        let yk = y + h - h * k as f64 / 4.0;
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\">{}</text>\n",
            x + w + 5.0,
            yk + 4.0,
            short(v)
        );
    }
    s += &format!(
        "<text transform=\"translate({:.1} {:.1}) rotate(-90)\" text-anchor=\"middle\">{}</text>\n",
        x + w + 62.0,
        y + h / 2.0,
        esc(label)
    );
    s
}

/// A number in at most four significant digits.
pub fn short(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-2..1e4).contains(&a) {
        let digits = (3 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round() {
        assert_eq!(tick_step(3000.0), 1000.0);
        assert_eq!(tick_step(8.8), 2.0);
    }

    #[test]
    fn colour_map_ends_and_clamps() {
        assert_eq!(colour(0.0), VIRIDIS[0]);
        assert_eq!(colour(1.0), VIRIDIS[8]);
        assert_eq!(colour(-3.0), VIRIDIS[0]);
        assert_eq!(colour(7.0), VIRIDIS[8]);
        assert_eq!(colour(f64::NAN), VIRIDIS[0]);
        assert_eq!(colour(0.5), VIRIDIS[4]);
    }

    #[test]
    fn short_numbers() {
        assert_eq!(short(2.5), "2.5");
        assert_eq!(short(1234.0), "1234");
        assert_eq!(short(0.0123), "0.0123");
        assert_eq!(short(1.5e-6), "1.50e-6");
    }
}
