//! Box plots like the paper's Figures 8-10 (Castro & Dosen 2022, section 3), written as SVG and
//! rasterised to PNG ([`raster`]).
//!
//! A box follows the common (matplotlib / Tukey 1977) convention: the box spans the first to the
//! third quartile (NumPy's linear quantiles, as the statistics use, `dorsal_core::stats::describe`),
//! a line marks the median, the whiskers reach the most extreme values within 1.5 IQR of the box,
//! and values beyond are drawn as open circles. Significance brackets join two boxes and carry
//! `*`, `**` or `***` for p < 0.05, 0.01 or 0.001 (the paper's Figures 8-10 legend).
//!
//! The SVG is plain text written here (no plotting crate); text uses the Ubuntu font that egui
//! ships, which [`raster`] loads, so the PNG looks the same on every machine.

pub mod raster;

use std::fmt::Write;

use dorsal_core::stats::describe::{describe, quantile};

/// One box: the values of one series in one group.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxEntry {
    /// Index into [`BoxPlot::series`] (the colour and legend entry).
    pub series: usize,
    /// The observations, seconds (any order; non-finite values are left out).
    pub values: Vec<f64>,
}

/// Boxes drawn side by side under one x label (an object, or a block).
#[derive(Clone, Debug, PartialEq)]
pub struct BoxGroup {
    /// Label under the group.
    pub label: String,
    /// Its boxes, left to right.
    pub boxes: Vec<BoxEntry>,
}

/// A box by position: group index and box index within the group.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoxRef {
    /// Group index.
    pub group: usize,
    /// Box index within the group.
    pub entry: usize,
}

/// A significance bracket between two boxes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bracket {
    /// One end.
    pub a: BoxRef,
    /// The other end.
    pub b: BoxRef,
    /// The (corrected) p-value; only p < 0.05 is drawn.
    pub p: f64,
}

/// A figure of grouped box plots.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxPlot {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis, with its unit, e.g. `TAT (s)`.
    pub y_label: String,
    /// Names of the series (legend); with one series no legend is drawn.
    pub series: Vec<String>,
    /// The groups, left to right.
    pub groups: Vec<BoxGroup>,
    /// Brackets; those with p >= 0.05 are ignored.
    pub brackets: Vec<Bracket>,
}

/// Sizes of a figure, pixels of the SVG (one PNG pixel per SVG pixel at scale 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotParams {
    /// Width of one box's slot when a group holds one box, px. Default 46 (own choice: boxes of
    /// a 10-object figure fill about 500 px, readable on a page).
    pub single_slot_px: f32,
    /// Width of one box's slot in a group of several, px. Default 15 (five blocks in 75 px).
    pub multi_slot_px: f32,
    /// Gap between groups of several boxes, px. Default 14.
    pub group_gap_px: f32,
    /// Box width as a fraction of its slot. Default 0.7.
    pub box_fraction: f32,
    /// Height of the data area, px. Default 300.
    pub plot_height_px: f32,
    /// Smallest plot width, px (narrow figures get wider slots). Default 280.
    pub min_plot_width_px: f32,
    /// Vertical space per bracket level, as a fraction of the data range. Default 0.075.
    pub bracket_step: f64,
    /// Most bracket levels drawn; further significant pairs are counted in a caption.
    /// Default 10 (beyond that the brackets dwarf the data).
    pub max_bracket_levels: usize,
    /// Font size of labels, px. Default 12.
    pub font_px: f32,
}

impl Default for PlotParams {
    fn default() -> Self {
        Self {
            single_slot_px: 46.0,
            multi_slot_px: 15.0,
            group_gap_px: 14.0,
            box_fraction: 0.7,
            plot_height_px: 300.0,
            min_plot_width_px: 280.0,
            bracket_step: 0.075,
            max_bracket_levels: 10,
            font_px: 12.0,
        }
    }
}

/// Colours of the series (the first ten of matplotlib's "tab10", a common colour-blind-aware
/// qualitative palette).
pub const PALETTE: [&str; 10] =
    ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];

/// Font family named in the SVG (loaded by [`raster`]; browsers fall back to sans-serif).
pub const FONT_FAMILY: &str = "Ubuntu, sans-serif";

/// The stars for a p-value: `***` p < 0.001, `**` p < 0.01, `*` p < 0.05, else none.
pub fn stars(p: f64) -> Option<&'static str> {
    if !p.is_finite() {
        None
    } else if p < 0.001 {
        Some("***")
    } else if p < 0.01 {
        Some("**")
    } else if p < 0.05 {
        Some("*")
    } else {
        None
    }
}

/// The drawn statistics of one box.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxStats {
    /// First quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub q3: f64,
    /// Lower whisker end: the smallest value at or above `q1 - 1.5 IQR`.
    pub whisker_low: f64,
    /// Upper whisker end: the largest value at or below `q3 + 1.5 IQR`.
    pub whisker_high: f64,
    /// Values outside the whiskers.
    pub outliers: Vec<f64>,
}

/// Factor of the IQR the whiskers reach (Tukey's 1.5).
pub const WHISKER_IQR: f64 = 1.5;

/// Box statistics of `values` (non-finite values dropped); `None` when no value is left.
pub fn box_stats(values: &[f64]) -> Option<BoxStats> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let s = describe(&v).ok()?;
    let lo = s.q1 - WHISKER_IQR * s.iqr;
    let hi = s.q3 + WHISKER_IQR * s.iqr;
    let inside = v.iter().copied().filter(|x| (lo..=hi).contains(x));
    let whisker_low = inside.clone().fold(f64::INFINITY, f64::min).min(s.q1);
    let whisker_high = inside.fold(f64::NEG_INFINITY, f64::max).max(s.q3);
    let mut outliers: Vec<f64> = v.iter().copied().filter(|x| !(lo..=hi).contains(x)).collect();
    outliers.sort_by(f64::total_cmp);
    // quantile() is the describe() definition; used here so both agree on the median.
    let median = quantile(&v, 0.5).unwrap_or(s.median);
    Some(BoxStats { q1: s.q1, median, q3: s.q3, whisker_low, whisker_high, outliers })
}

/// "Nice" tick spacing (1, 2 or 5 times a power of ten) for about `target` ticks over `range`.
pub fn nice_step(range: f64, target: usize) -> f64 {
    if !(range.is_finite() && range > 0.0) {
        return 1.0;
    }
    let raw = range / target.max(1) as f64;
    let power = 10f64.powf(raw.log10().floor());
    let f = raw / power;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * power
}

/// Escapes text for XML.
fn xml(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Brackets assigned to levels (0 = lowest) so that brackets on one level do not overlap;
/// narrow spans first. Returns `(level, x_left, x_right, stars)` and the number left out.
fn stack_brackets(
    brackets: &[(f32, f32, &'static str, f64)],
    max_levels: usize,
) -> (Vec<(usize, f32, f32, &'static str)>, usize) {
    let mut order: Vec<usize> = (0..brackets.len()).collect();
    // Most significant first (kept when levels run out), then narrow spans.
    order.sort_by(|&i, &j| {
        let (a, b) = (&brackets[i], &brackets[j]);
        a.3.total_cmp(&b.3).then((a.1 - a.0).total_cmp(&(b.1 - b.0))).then(i.cmp(&j))
    });
    let mut levels: Vec<Vec<(f32, f32)>> = Vec::new();
    let mut placed = Vec::new();
    let mut left_out = 0;
    for i in order {
        let (x0, x1, mark, _) = brackets[i];
        let free = levels.iter().position(|spans| spans.iter().all(|&(a, b)| x1 + 4.0 < a || x0 > b + 4.0));
        let level = match free {
            Some(l) => l,
            None if levels.len() < max_levels => {
                levels.push(Vec::new());
                levels.len() - 1
            }
            None => {
                left_out += 1;
                continue;
            }
        };
        levels[level].push((x0, x1));
        placed.push((level, x0, x1, mark));
    }
    (placed, left_out)
}

impl BoxPlot {
    /// Horizontal layout: box centres per group, group centres, slot width and plot width (px
    /// from the left edge of the plot area).
    fn layout_x(&self, params: &PlotParams) -> (Vec<Vec<f32>>, Vec<f32>, f32, f32) {
        let multi = self.groups.iter().any(|g| g.boxes.len() > 1);
        let total_boxes: usize = self.groups.iter().map(|g| g.boxes.len().max(1)).sum();
        let gaps = if multi { self.groups.len().saturating_sub(1) as f32 * params.group_gap_px } else { 0.0 };
        let mut slot = if multi { params.multi_slot_px } else { params.single_slot_px };
        let natural = total_boxes as f32 * slot + gaps;
        if natural < params.min_plot_width_px && total_boxes > 0 {
            slot = (params.min_plot_width_px - gaps) / total_boxes as f32;
        }
        let width = (total_boxes as f32 * slot + gaps).max(params.min_plot_width_px);
        let mut centres = Vec::with_capacity(self.groups.len());
        let mut group_centres = Vec::with_capacity(self.groups.len());
        let mut x = 0.0;
        for g in &self.groups {
            let n = g.boxes.len().max(1);
            let start = x;
            centres.push((0..g.boxes.len()).map(|i| start + (i as f32 + 0.5) * slot).collect());
            group_centres.push(start + n as f32 * slot / 2.0);
            x += n as f32 * slot + if multi { params.group_gap_px } else { 0.0 };
        }
        (centres, group_centres, slot, width)
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self, params: &PlotParams) -> String {
        let (centres, group_centres, slot, plot_w) = self.layout_x(params);
        let stats: Vec<Vec<Option<BoxStats>>> =
            self.groups.iter().map(|g| g.boxes.iter().map(|b| box_stats(&b.values)).collect()).collect();
        let all = stats.iter().flatten().flatten();
        let data_min = all.clone().map(|s| s.outliers.first().copied().unwrap_or(s.whisker_low).min(s.whisker_low)).fold(f64::INFINITY, f64::min);
        let data_max = all.map(|s| s.outliers.last().copied().unwrap_or(s.whisker_high).max(s.whisker_high)).fold(f64::NEG_INFINITY, f64::max);
        let (data_min, data_max) = if data_min.is_finite() { (data_min, data_max) } else { (0.0, 1.0) };
        // y from 0 (TAT is a duration) unless the data lie far above it.
        let y_min = if data_min > 0.0 && data_min < 0.5 * data_max { 0.0 } else { (data_min - 0.05 * (data_max - data_min).max(1e-9)).max(0.0).min(data_min) };
        let span = (data_max - y_min).max(1e-9);

        let marks: Vec<(f32, f32, &'static str, f64)> = self
            .brackets
            .iter()
            .filter_map(|b| {
                let mark = stars(b.p)?;
                let xa = *centres.get(b.a.group)?.get(b.a.entry)?;
                let xb = *centres.get(b.b.group)?.get(b.b.entry)?;
                Some((xa.min(xb), xa.max(xb), mark, b.p))
            })
            .collect();
        let (placed, left_out) = stack_brackets(&marks, params.max_bracket_levels);
        let levels = placed.iter().map(|p| p.0 + 1).max().unwrap_or(0);
        let step = span * params.bracket_step;
        let y_max = data_max + span * 0.04 + levels as f64 * step + if levels > 0 { step * 0.3 } else { 0.0 };

        let font = params.font_px;
        let legend = self.series.len() > 1;
        let left = 64.0;
        let right = if legend { 96.0 } else { 20.0 };
        let top = 34.0;
        let bottom = 52.0 + if left_out > 0 { 16.0 } else { 0.0 };
        let w = left + plot_w + right;
        let h = top + params.plot_height_px + bottom;
        let ph = params.plot_height_px;
        let y_px = |v: f64| top + ph - ((v - y_min) / (y_max - y_min) * f64::from(ph)) as f32;
        let x_px = |x: f32| left + x;

        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="{FONT_FAMILY}" font-size="{font}">"#
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="20" text-anchor="middle" font-size="{:.0}">{}</text>"#,
            left + plot_w / 2.0,
            font + 2.0,
            xml(&self.title)
        );
        // Grid and y ticks.
        let tick = nice_step(y_max - y_min, 6);
        let mut t = (y_min / tick).ceil() * tick;
        while t <= y_max + 1e-9 {
            let y = y_px(t);
            let _ = writeln!(
                s,
                r##"<line x1="{left:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e6e6e6"/>"##,
                left + plot_w
            );
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
                left - 6.0,
                y + font * 0.35,
                format_tick(t, tick)
            );
            t += tick;
        }
        // Axes.
        let _ = writeln!(
            s,
            r#"<rect x="{left:.1}" y="{top:.1}" width="{plot_w:.1}" height="{ph:.1}" fill="none" stroke="black"/>"#
        );
        let yl_x = 18.0;
        let yl_y = top + ph / 2.0;
        let _ = writeln!(
            s,
            r#"<text x="{yl_x:.1}" y="{yl_y:.1}" text-anchor="middle" transform="rotate(-90 {yl_x:.1} {yl_y:.1})">{}</text>"#,
            xml(&self.y_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            left + plot_w / 2.0,
            top + ph + 38.0,
            xml(&self.x_label)
        );
        for (g, gc) in self.groups.iter().zip(&group_centres) {
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                x_px(*gc),
                top + ph + 17.0,
                xml(&g.label)
            );
        }
        // Boxes.
        let bw = slot * params.box_fraction;
        for (gi, g) in self.groups.iter().enumerate() {
            for (bi, b) in g.boxes.iter().enumerate() {
                let Some(st) = &stats[gi][bi] else { continue };
                let cx = x_px(centres[gi][bi]);
                let colour = PALETTE[b.series % PALETTE.len()];
                let (yq1, yq3, ym) = (y_px(st.q1), y_px(st.q3), y_px(st.median));
                let (ylo, yhi) = (y_px(st.whisker_low), y_px(st.whisker_high));
                let cap = bw * 0.25;
                let _ = writeln!(
                    s,
                    r#"<g stroke="{colour}" stroke-width="1.2"><line x1="{cx:.1}" y1="{ylo:.1}" x2="{cx:.1}" y2="{yq1:.1}"/><line x1="{cx:.1}" y1="{yq3:.1}" x2="{cx:.1}" y2="{yhi:.1}"/><line x1="{:.1}" y1="{ylo:.1}" x2="{:.1}" y2="{ylo:.1}"/><line x1="{:.1}" y1="{yhi:.1}" x2="{:.1}" y2="{yhi:.1}"/></g>"#,
                    cx - cap,
                    cx + cap,
                    cx - cap,
                    cx + cap
                );
                let _ = writeln!(
                    s,
                    r#"<rect x="{:.1}" y="{yq3:.1}" width="{bw:.1}" height="{:.1}" fill="{colour}" fill-opacity="0.3" stroke="{colour}" stroke-width="1.2"/>"#,
                    cx - bw / 2.0,
                    (yq1 - yq3).max(0.5)
                );
                let _ = writeln!(
                    s,
                    r#"<line x1="{:.1}" y1="{ym:.1}" x2="{:.1}" y2="{ym:.1}" stroke="black" stroke-width="1.8"/>"#,
                    cx - bw / 2.0,
                    cx + bw / 2.0
                );
                for o in &st.outliers {
                    let _ = writeln!(
                        s,
                        r#"<circle cx="{cx:.1}" cy="{:.1}" r="2.5" fill="none" stroke="{colour}"/>"#,
                        y_px(*o)
                    );
                }
            }
        }
        // Brackets.
        for (level, x0, x1, mark) in &placed {
            let yb = y_px(data_max + span * 0.04 + *level as f64 * step + step * 0.45);
            let tick_px = 4.0;
            let (xa, xb) = (x_px(*x0), x_px(*x1));
            let _ = writeln!(
                s,
                r#"<path d="M{xa:.1},{:.1} V{yb:.1} H{xb:.1} V{:.1}" fill="none" stroke="black" stroke-width="1"/>"#,
                yb + tick_px,
                yb + tick_px
            );
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="{:.0}">{mark}</text>"#,
                (xa + xb) / 2.0,
                yb + 1.0,
                font + 1.0
            );
        }
        if left_out > 0 {
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="{:.0}">{left_out} more significant pair(s) not drawn; see results.md</text>"#,
                left + plot_w / 2.0,
                h - 8.0,
                font - 1.0
            );
        }
        if legend {
            for (i, name) in self.series.iter().enumerate() {
                let y = top + 10.0 + i as f32 * (font + 6.0);
                let x = left + plot_w + 12.0;
                let colour = PALETTE[i % PALETTE.len()];
                let _ = writeln!(
                    s,
                    r#"<rect x="{x:.1}" y="{:.1}" width="12" height="10" fill="{colour}" fill-opacity="0.3" stroke="{colour}"/><text x="{:.1}" y="{y:.1}">{}</text>"#,
                    y - 9.0,
                    x + 17.0,
                    xml(name)
                );
            }
        }
        s.push_str("</svg>\n");
        s
    }
}

/// A tick label with as many decimals as the step needs.
fn format_tick(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stars_follow_the_paper_thresholds() {
        assert_eq!(stars(0.0009), Some("***"));
        assert_eq!(stars(0.001), Some("**"));
        assert_eq!(stars(0.0099), Some("**"));
        assert_eq!(stars(0.01), Some("*"));
        assert_eq!(stars(0.049), Some("*"));
        assert_eq!(stars(0.05), None);
        assert_eq!(stars(f64::NAN), None);
    }

    #[test]
    fn box_stats_use_whiskers_within_one_and_a_half_iqr() {
        // Quartiles of 1..=9: 3 and 7, IQR 4; 30 lies beyond 7 + 6 = 13.
        let mut v: Vec<f64> = (1..=9).map(f64::from).collect();
        v.push(30.0);
        let s = box_stats(&v).unwrap();
        assert!((s.median - 5.5).abs() < 1e-12);
        assert!((s.q1 - 3.25).abs() < 1e-12 && (s.q3 - 7.75).abs() < 1e-12);
        assert!((s.whisker_high - 9.0).abs() < 1e-12 && (s.whisker_low - 1.0).abs() < 1e-12);
        assert_eq!(s.outliers, vec![30.0]);
        assert!(box_stats(&[f64::NAN]).is_none());
    }

    #[test]
    fn nice_steps() {
        assert!((nice_step(10.0, 5) - 2.0).abs() < 1e-12);
        assert!((nice_step(0.7, 6) - 0.2).abs() < 1e-12);
        assert!((nice_step(48.0, 6) - 10.0).abs() < 1e-12);
        assert!((nice_step(f64::NAN, 6) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn brackets_stack_without_overlap_and_count_what_does_not_fit() {
        let b = [(0.0, 100.0, "*", 0.01), (10.0, 20.0, "**", 0.001), (30.0, 40.0, "*", 0.02), (0.0, 50.0, "*", 0.04)];
        let (placed, left_out) = stack_brackets(&b, 2);
        assert_eq!(left_out, 1);
        for (i, a) in placed.iter().enumerate() {
            for c in &placed[i + 1..] {
                if a.0 == c.0 {
                    assert!(a.2 + 4.0 < c.1 || a.1 > c.2 + 4.0, "{a:?} overlaps {c:?}");
                }
            }
        }
        // The most significant pairs are kept.
        assert!(placed.iter().any(|p| p.3 == "**"));
    }

    #[test]
    fn svg_has_boxes_brackets_labels_and_escapes_text() {
        let plot = BoxPlot {
            title: "A & B".into(),
            x_label: "Block".into(),
            y_label: "TAT (s)".into(),
            series: vec!["only".into()],
            groups: (1..=3)
                .map(|b| BoxGroup {
                    label: format!("{b}"),
                    boxes: vec![BoxEntry { series: 0, values: vec![10.0 - f64::from(b), 11.0, 9.5, 8.0] }],
                })
                .collect(),
            brackets: vec![
                Bracket { a: BoxRef { group: 0, entry: 0 }, b: BoxRef { group: 2, entry: 0 }, p: 0.004 },
                Bracket { a: BoxRef { group: 0, entry: 0 }, b: BoxRef { group: 1, entry: 0 }, p: 0.2 },
                Bracket { a: BoxRef { group: 0, entry: 0 }, b: BoxRef { group: 9, entry: 0 }, p: 0.001 },
            ],
        };
        let svg = plot.to_svg(&PlotParams::default());
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("A &amp; B") && svg.contains("TAT (s)"));
        assert_eq!(svg.matches("fill-opacity=\"0.3\"").count(), 3, "three boxes, no legend");
        assert_eq!(svg.matches("<path").count(), 1, "one significant bracket with a valid end");
        assert!(svg.contains(">**</text>"));
    }
}
