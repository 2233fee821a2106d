//! The results of an analysed trial table (paper 2.7 and 3.2-3.4), as files: `results.json`
//! (the [`Analysis`], whose fields include the JSON contract), `results.md` (Markdown
//! tables) and box plots like the paper's Figures 8-10 as SVG and PNG.
//!
//! Figures per phase `N`: `phaseN_blocks` (Figure 8A/9A: each subject's median per block,
//! brackets for Wilcoxon + Bonferroni p < 0.05), `phaseN_objects_by_block` (8B/9B: per object,
//! each subject's median per block, brackets for that object's Wilcoxon + Bonferroni),
//! `phaseN_objects` (8C/9C: each subject's median per object over all blocks, brackets for
//! Tukey's HSD); with two phases `phase_comparison` (Figure 10: per object, Phase I against
//! Phase II, brackets for the Wilcoxon test).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use dorsal_core::stats::analysis::{BlockPairTest, FriedmanResult, PhaseAnalysis};
use dorsal_core::stats::{Analysis, ObjectId};

use crate::plots::raster::svg_to_png;
use crate::plots::{BoxEntry, BoxGroup, BoxPlot, BoxRef, Bracket, PlotParams, stars};

/// How the results are written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResultsParams {
    /// Figure sizes.
    pub plot: PlotParams,
    /// PNG pixels per SVG pixel. Default 2 (sharp on high-density screens and in print at about
    /// 150 dpi for a 6-inch-wide figure).
    pub png_scale: f32,
}

impl Default for ResultsParams {
    fn default() -> Self {
        Self { plot: PlotParams::default(), png_scale: 2.0 }
    }
}

/// Roman numeral of a phase (the paper says Phase I and Phase II).
pub fn phase_name(phase: u32) -> String {
    match phase {
        1 => "Phase I".into(),
        2 => "Phase II".into(),
        3 => "Phase III".into(),
        n => format!("Phase {n}"),
    }
}

/// Y-axis label of every figure.
pub const TAT_LABEL: &str = "TAT (s)";

fn block_brackets(tests: &[BlockPairTest], index_of: impl Fn(u32) -> Option<BoxRef>) -> Vec<Bracket> {
    tests
        .iter()
        .filter_map(|t| Some(Bracket { a: index_of(t.a)?, b: index_of(t.b)?, p: t.p_bonferroni? }))
        .collect()
}

/// Figure 8A/9A.
pub fn blocks_figure(phase: &PhaseAnalysis) -> BoxPlot {
    let blocks: Vec<u32> = phase.blocks.iter().map(|b| b.block).collect();
    let groups = blocks
        .iter()
        .map(|&b| BoxGroup {
            label: b.to_string(),
            boxes: vec![BoxEntry {
                series: 0,
                values: phase.subject_blocks.iter().filter(|s| s.block == b).map(|s| s.median_s).collect(),
            }],
        })
        .collect();
    let index_of =
        |b: u32| blocks.iter().position(|&x| x == b).map(|group| BoxRef { group, entry: 0 });
    BoxPlot {
        title: format!("{}: each subject's median TAT per block", phase_name(phase.phase)),
        x_label: "Block".into(),
        y_label: TAT_LABEL.into(),
        series: vec!["subjects".into()],
        groups,
        brackets: block_brackets(&phase.wilcoxon_blocks, index_of),
    }
}

/// Figure 8B/9B.
pub fn objects_by_block_figure(phase: &PhaseAnalysis) -> BoxPlot {
    let blocks: Vec<u32> = phase.blocks.iter().map(|b| b.block).collect();
    let objects: Vec<ObjectId> = phase.objects.iter().map(|o| o.object).collect();
    let mut groups = Vec::new();
    let mut brackets = Vec::new();
    for (gi, &object) in objects.iter().enumerate() {
        let present: Vec<u32> = blocks
            .iter()
            .copied()
            .filter(|&b| phase.object_blocks.iter().any(|ob| ob.object == object && ob.block == b))
            .collect();
        let boxes = present
            .iter()
            .filter_map(|&b| {
                let ob = phase.object_blocks.iter().find(|ob| ob.object == object && ob.block == b)?;
                Some(BoxEntry {
                    series: blocks.iter().position(|&x| x == b).unwrap_or(0),
                    values: ob.values_s.clone(),
                })
            })
            .collect();
        groups.push(BoxGroup { label: object.to_string(), boxes });
        if let Some(tests) = phase.object_block_tests.iter().find(|t| t.object == object) {
            let index_of =
                |b: u32| present.iter().position(|&x| x == b).map(|entry| BoxRef { group: gi, entry });
            brackets.extend(block_brackets(&tests.wilcoxon, index_of));
        }
    }
    BoxPlot {
        title: format!("{}: median TAT per object and block", phase_name(phase.phase)),
        x_label: "Object".into(),
        y_label: TAT_LABEL.into(),
        series: blocks.iter().map(|b| format!("Block {b}")).collect(),
        groups,
        brackets,
    }
}

/// Figure 8C/9C.
pub fn objects_figure(phase: &PhaseAnalysis) -> BoxPlot {
    let objects: Vec<ObjectId> = phase.objects.iter().map(|o| o.object).collect();
    let index_of =
        |o: ObjectId| objects.iter().position(|&x| x == o).map(|group| BoxRef { group, entry: 0 });
    BoxPlot {
        title: format!("{}: median TAT per object over all blocks", phase_name(phase.phase)),
        x_label: "Object".into(),
        y_label: TAT_LABEL.into(),
        series: vec!["subjects".into()],
        groups: phase
            .objects
            .iter()
            .map(|o| BoxGroup {
                label: o.object.to_string(),
                boxes: vec![BoxEntry { series: 0, values: o.values_s.clone() }],
            })
            .collect(),
        brackets: phase
            .tukey_objects
            .iter()
            .filter_map(|t| Some(Bracket { a: index_of(t.a)?, b: index_of(t.b)?, p: t.p? }))
            .collect(),
    }
}

/// Figure 10; `None` without a phase comparison.
pub fn phase_comparison_figure(analysis: &Analysis) -> Option<BoxPlot> {
    let first = analysis.phase_comparison.first()?;
    let [pa, pb] = first.phases;
    let phase = |n: u32| analysis.phases.iter().find(|p| p.phase == n);
    let (a, b) = (phase(pa)?, phase(pb)?);
    let values = |p: &PhaseAnalysis, o: ObjectId| {
        p.objects.iter().find(|x| x.object == o).map(|x| x.values_s.clone()).unwrap_or_default()
    };
    let mut groups = Vec::new();
    let mut brackets = Vec::new();
    for (gi, c) in analysis.phase_comparison.iter().enumerate() {
        groups.push(BoxGroup {
            label: c.object.to_string(),
            boxes: vec![
                BoxEntry { series: 0, values: values(a, c.object) },
                BoxEntry { series: 1, values: values(b, c.object) },
            ],
        });
        if let Some(p) = c.p {
            brackets.push(Bracket { a: BoxRef { group: gi, entry: 0 }, b: BoxRef { group: gi, entry: 1 }, p });
        }
    }
    Some(BoxPlot {
        title: format!("Median TAT per object: {} against {}", phase_name(pa), phase_name(pb)),
        x_label: "Object".into(),
        y_label: TAT_LABEL.into(),
        series: vec![phase_name(pa), phase_name(pb)],
        groups,
        brackets,
    })
}

/// Every figure with its file stem.
pub fn figures(analysis: &Analysis) -> Vec<(String, BoxPlot)> {
    let mut out = Vec::new();
    for p in &analysis.phases {
        out.push((format!("phase{}_blocks", p.phase), blocks_figure(p)));
        out.push((format!("phase{}_objects_by_block", p.phase), objects_by_block_figure(p)));
        out.push((format!("phase{}_objects", p.phase), objects_figure(p)));
    }
    if let Some(f) = phase_comparison_figure(analysis) {
        out.push(("phase_comparison".into(), f));
    }
    out
}

/// A number with `d` decimals, or `-` for none.
fn num(v: Option<f64>, d: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.d$}"))
}

/// A p-value: four decimals, scientific below 0.0001, `-` for none.
pub fn p_value(p: Option<f64>) -> String {
    match p {
        None => "-".into(),
        Some(p) if p < 1e-4 => format!("{p:.1e}"),
        Some(p) => format!("{p:.4}"),
    }
}

fn mark(p: Option<f64>) -> &'static str {
    p.and_then(stars).unwrap_or("")
}

/// `M{IQR}` as the paper writes it, seconds with two decimals.
pub fn m_iqr(median_s: f64, iqr_s: f64) -> String {
    format!("{median_s:.2}{{{iqr_s:.2}}}")
}

fn friedman_line(f: &FriedmanResult) -> String {
    format!(
        "chi2 = {}, p = {} {} (n = {} subjects, k = {} blocks)",
        num(f.statistic, 3),
        p_value(f.p),
        mark(f.p),
        f.n_subjects,
        f.k
    )
}

fn wilcoxon_table(out: &mut String, tests: &[BlockPairTest]) {
    let _ = writeln!(out, "| blocks | W | p | p (Bonferroni) | n | |");
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---|");
    for t in tests {
        let _ = writeln!(
            out,
            "| {} vs {} | {} | {} | {} | {} | {} |",
            t.a,
            t.b,
            num(t.statistic, 1),
            p_value(t.p),
            p_value(t.p_bonferroni),
            t.n_subjects,
            mark(t.p_bonferroni)
        );
    }
}

fn phase_markdown(out: &mut String, p: &PhaseAnalysis) {
    let name = phase_name(p.phase);
    let blocks: Vec<u32> = p.blocks.iter().map(|b| b.block).collect();
    let _ = writeln!(out, "## {name}\n");

    let _ = writeln!(out, "### Per subject per block (assessment 1, Figure {}A)\n", 7 + p.phase);
    let _ = writeln!(out, "Each subject's median TAT in each block, seconds; the last row is M{{IQR}} over subjects.\n");
    let header: Vec<String> = blocks.iter().map(|b| format!("block {b}")).collect();
    let _ = writeln!(out, "| subject | {} |", header.join(" | "));
    let _ = writeln!(out, "|---|{}", "---:|".repeat(blocks.len()));
    let mut subjects: Vec<&str> = p.subject_blocks.iter().map(|s| s.subject.as_str()).collect();
    subjects.dedup();
    for s in &subjects {
        let cells: Vec<String> = blocks
            .iter()
            .map(|&b| {
                p.subject_blocks
                    .iter()
                    .find(|x| x.subject == *s && x.block == b)
                    .map_or_else(|| "-".into(), |x| format!("{:.2}", x.median_s))
            })
            .collect();
        let _ = writeln!(out, "| {s} | {} |", cells.join(" | "));
    }
    let cells: Vec<String> = p.blocks.iter().map(|b| format!("**{}**", m_iqr(b.median_s, b.iqr_s))).collect();
    let _ = writeln!(out, "| M{{IQR}} | {} |\n", cells.join(" | "));

    let _ = writeln!(out, "### Shapiro-Wilk (per-subject block medians)\n");
    let _ = writeln!(out, "| block | W | p | n |");
    let _ = writeln!(out, "|---|---:|---:|---:|");
    for s in &p.shapiro_blocks {
        let _ = writeln!(out, "| {} | {} | {} | {} |", s.block, num(s.w, 4), p_value(s.p), s.n_subjects);
    }
    let _ = writeln!(out);
    let _ = writeln!(out, "### Friedman across blocks\n\n{}\n", friedman_line(&p.friedman_blocks));
    let _ = writeln!(out, "### Wilcoxon signed-rank between blocks, Bonferroni-corrected\n");
    wilcoxon_table(out, &p.wilcoxon_blocks);
    let _ = writeln!(out);

    let _ = writeln!(out, "### Per object per block (assessment 2, Figure {}B)\n", 7 + p.phase);
    let _ = writeln!(out, "M{{IQR}} over subjects of each subject's median, seconds; Friedman across blocks per object; significant Wilcoxon pairs (Bonferroni).\n");
    let _ = writeln!(out, "| object | {} | Friedman p | significant pairs |", header.join(" | "));
    let _ = writeln!(out, "|---|{}---:|---|", "---:|".repeat(blocks.len()));
    for o in &p.objects {
        let cells: Vec<String> = blocks
            .iter()
            .map(|&b| {
                p.object_blocks
                    .iter()
                    .find(|x| x.object == o.object && x.block == b)
                    .map_or_else(|| "-".into(), |x| m_iqr(x.median_s, x.iqr_s))
            })
            .collect();
        let tests = p.object_block_tests.iter().find(|t| t.object == o.object);
        let fp = tests.and_then(|t| t.friedman.p);
        let pairs: Vec<String> = tests
            .map(|t| {
                t.wilcoxon
                    .iter()
                    .filter_map(|w| stars(w.p_bonferroni?).map(|m| format!("{}-{} {m}", w.a, w.b)))
                    .collect()
            })
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "| {} | {} | {} {} | {} |",
            o.object,
            cells.join(" | "),
            p_value(fp),
            mark(fp),
            pairs.join(", ")
        );
    }
    let _ = writeln!(out);

    let _ = writeln!(out, "### Per object over all blocks (assessment 3, Figure {}C)\n", 7 + p.phase);
    let _ = writeln!(out, "| object | M{{IQR}} (s) | n |");
    let _ = writeln!(out, "|---|---:|---:|");
    for o in &p.objects {
        let _ = writeln!(out, "| {} | {} | {} |", o.object, m_iqr(o.median_s, o.iqr_s), o.n_subjects);
    }
    let _ = writeln!(out);
    let _ = writeln!(out, "### Tukey HSD across objects\n");
    let _ = writeln!(out, "| pair | mean difference (s) | q | p | |");
    let _ = writeln!(out, "|---|---:|---:|---:|---|");
    for t in &p.tukey_objects {
        let _ = writeln!(
            out,
            "| {} vs {} | {:.2} | {} | {} | {} |",
            t.a,
            t.b,
            t.mean_difference_s,
            num(t.statistic, 3),
            p_value(t.p),
            mark(t.p)
        );
    }
    let _ = writeln!(out);
    if !p.notes.is_empty() {
        let _ = writeln!(out, "Notes:\n");
        for n in &p.notes {
            let _ = writeln!(out, "- {n}");
        }
        let _ = writeln!(out);
    }
}

/// `results.md`: every table of the analysis, then `extra` sections (Markdown) if any.
pub fn markdown(analysis: &Analysis, extra: &[String]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Results\n");
    let _ = writeln!(
        out,
        "Time to accomplish the task (TAT) as in Castro & Dosen 2022, section 2.7: per-subject medians, \
         reported as M{{IQR}} in seconds. {} trials, {} used (successful, finite TAT). Stars: * p < 0.05, \
         ** p < 0.01, *** p < 0.001.\n",
        analysis.trials_total, analysis.trials_used
    );
    for p in &analysis.phases {
        phase_markdown(&mut out, p);
    }
    if let Some(first) = analysis.phase_comparison.first() {
        let [a, b] = first.phases;
        let _ = writeln!(out, "## {} against {} (Figure 10)\n", phase_name(a), phase_name(b));
        let _ = writeln!(out, "Wilcoxon signed-rank of each subject's median per object, paired by subject.\n");
        let _ = writeln!(out, "| object | {} M{{IQR}} | {} M{{IQR}} | W | p | n | |", phase_name(a), phase_name(b));
        let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---|");
        let summary = |n: u32, o: ObjectId| {
            analysis
                .phases
                .iter()
                .find(|p| p.phase == n)
                .and_then(|p| p.objects.iter().find(|x| x.object == o))
                .map_or_else(|| "-".into(), |x| m_iqr(x.median_s, x.iqr_s))
        };
        for c in &analysis.phase_comparison {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} |",
                c.object,
                summary(a, c.object),
                summary(b, c.object),
                num(c.statistic, 1),
                p_value(c.p),
                c.n_subjects,
                mark(c.p)
            );
        }
        let _ = writeln!(out);
    }
    for e in extra {
        out.push_str(e);
        if !e.ends_with('\n') {
            out.push('\n');
        }
        out.push('\n');
    }
    if !analysis.notes.is_empty() {
        let _ = writeln!(out, "## Notes\n");
        for n in &analysis.notes {
            let _ = writeln!(out, "- {n}");
        }
    }
    out
}

/// Writes `results.json`, `results.md` and every figure as SVG and PNG into `dir` (created if
/// missing); returns the files written. `extra_markdown` sections go at the end of `results.md`.
pub fn write_results(
    dir: &Path,
    analysis: &Analysis,
    extra_markdown: &[String],
    params: &ResultsParams,
) -> anyhow::Result<Vec<PathBuf>> {
    use anyhow::Context;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    let mut write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        let path = dir.join(name);
        std::fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
        Ok(())
    };
    write("results.json", serde_json::to_string_pretty(analysis)?.as_bytes())?;
    write("results.md", markdown(analysis, extra_markdown).as_bytes())?;
    for (stem, figure) in figures(analysis) {
        let svg = figure.to_svg(&params.plot);
        let png = svg_to_png(&svg, params.png_scale).with_context(|| format!("figure {stem}"))?;
        write(&format!("{stem}.svg"), svg.as_bytes())?;
        write(&format!("{stem}.png"), &png)?;
    }
    Ok(written)
}
