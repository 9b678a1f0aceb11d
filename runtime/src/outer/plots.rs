//! PNG plots of a run (plotters' bitmap backend; text through ab_glyph with
//! the DejaVu Sans Mono font shipped in `runtime/assets/`, so no system font
//! library is needed).
//!
//! - `validation.png`: best and mean score earned per outer iteration
//!   (reused scores of duplicates do not count as new), the best so far, and
//!   the baselines scored as candidates drawn as dashed reference lines;
//! - `search.png`: per iteration, the share of duplicates and of candidates
//!   with an operation on constants only, and the number of distinct and of
//!   novel formulas;
//! - `formulas.png`: share of sampled formulas per lint (veto,
//!   amplification, hackable) and rejected, and mean formula length;
//! - `splits.png`: final-protocol success per split and row.
//!
//! Every series has its own colour from one colour-blind-safe palette, and
//! iteration axes have integer ticks only.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::IterationRecord;
use super::race::{Kind, Race, Status};
use super::results::Table;
use super::search::Reference;

/// The Okabe–Ito palette (distinct for colour-blind readers too), in the
/// order series take it.
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(0, 0, 0),       // black
    RGBColor(240, 228, 66),  // yellow
];

/// The `i`-th colour of [`PALETTE`] (cycling).
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Tick label of an iteration axis: integers only (the axis's "nice" key
/// points may fall on halves, which stay unlabelled).
fn iteration_label(x: &f64) -> String {
    let r = x.round();
    if (x - r).abs() < 1e-9 && r >= 0.0 {
        format!("{}", r as i64)
    } else {
        String::new()
    }
}

/// Label count for an axis of `n` iterations (`0.5 ..= n + 0.5`): at most
/// one per iteration, and few enough to read.
fn iteration_ticks(n: usize) -> usize {
    n.clamp(1, 12) + 1
}

/// A named line and its colour.
type Series = (&'static str, Vec<(f64, f64)>, RGBColor);

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSansMono.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // A font that fails to load only costs the plots their text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e}")
}

/// A chart of `f64 × f64` on a bitmap.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws each series as a line with dots, and the legend.
fn lines_with_legend<'a, const N: usize>(
    chart: &mut Chart<'a, 'a>,
    series: [Series; N],
) -> Result<()> {
    for (name, pts, color) in series {
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))
            .map_err(err)?;
    }
    legend(chart)
}

/// The legend box every chart shares.
fn legend<'a>(chart: &mut Chart<'a, 'a>) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)
}

/// Writes `validation.png`, `formulas.png` and `search.png` into `dir`;
/// `references` are drawn as lines on `validation.png`.
pub fn outer(dir: &Path, history: &[IterationRecord], references: &[Reference]) -> Result<()> {
    if history.is_empty() {
        return Ok(());
    }
    register_font();
    std::fs::create_dir_all(dir).map_err(err)?;
    let n = history.len() as f64;
    let xs = |f: &dyn Fn(&IterationRecord) -> f64| -> Vec<(f64, f64)> {
        history.iter().map(|h| (h.iteration as f64, f(h))).collect()
    };

    {
        let path = dir.join("validation.png");
        let root = BitMapBackend::new(&path, VALIDATION_SIZE).into_drawing_area();
        validation(&root, history, references)?;
        root.present().map_err(err)?;
    }

    {
        let path = dir.join("formulas.png");
        let root = BitMapBackend::new(&path, (800, 640)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (top, bottom) = root.split_vertically(360);
        let share = |code: &'static str| {
            move |h: &IterationRecord| {
                let c = &h.candidates;
                c.iter()
                    .filter(|c| {
                        if code == "rejected" {
                            !c.report.accepted
                        } else {
                            c.report.lints.iter().any(|l| l == code)
                        }
                    })
                    .count() as f64
                    / c.len().max(1) as f64
            }
        };
        let mut chart = ChartBuilder::on(&top)
            .caption("share of sampled formulas per lint", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(48)
            .build_cartesian_2d(0.5..n + 0.5, 0.0..1.0)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(iteration_ticks(history.len()))
            .x_label_formatter(&iteration_label)
            .y_desc("share")
            .draw()
            .map_err(err)?;
        let lints: [(&str, RGBColor); 4] = [
            ("veto", colour(1)),
            ("amplification", colour(0)),
            ("hackable", colour(3)),
            ("rejected", colour(6)),
        ];
        for (code, color) in lints {
            chart
                .draw_series(LineSeries::new(xs(&share(code)), color.stroke_width(2)))
                .map_err(err)?
                .label(code)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        legend(&mut chart)?;
        let lens = xs(&|h| {
            h.candidates
                .iter()
                .map(|c| c.sample.len() as f64)
                .sum::<f64>()
                / h.candidates.len().max(1) as f64
        });
        let ymax = lens.iter().map(|p| p.1).fold(1.0, f64::max) * 1.2;
        let mut chart = ChartBuilder::on(&bottom)
            .caption("mean formula length (tokens)", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(0.5..n + 0.5, 0.0..ymax)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(iteration_ticks(history.len()))
            .x_label_formatter(&iteration_label)
            .x_desc("outer iteration")
            .y_desc("tokens")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(lens, colour(2).stroke_width(2)))
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    search(dir, history)
}

/// Size of `validation.png`.
const VALIDATION_SIZE: (u32, u32) = (800, 480);

/// Draws `validation.png`'s chart on `root`.
fn validation(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    history: &[IterationRecord],
    references: &[Reference],
) -> Result<()> {
    let n = history.len() as f64;
    let xs = |f: &dyn Fn(&IterationRecord) -> f64| -> Vec<(f64, f64)> {
        history.iter().map(|h| (h.iteration as f64, f(h))).collect()
    };
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(root)
        .caption(
            "validation score earned per outer iteration",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(0.5..n + 0.5, 0.0..1.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_labels(iteration_ticks(history.len()))
        .x_label_formatter(&iteration_label)
        .x_desc("outer iteration")
        .y_desc("validation score (new)")
        .draw()
        .map_err(err)?;
    // The baselines scored as candidates: what the search has to beat.
    for (k, r) in references.iter().enumerate() {
        let color = colour(3 + k);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.5, r.score), (n + 0.5, r.score)],
                8,
                6,
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(format!("{} (baseline, same inner run)", r.name))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    let mut so_far = 0.0f64;
    let best_so_far: Vec<(f64, f64)> = history
        .iter()
        .map(|h| {
            so_far = so_far.max(h.best);
            (h.iteration as f64, so_far)
        })
        .collect();
    let series: [Series; 3] = [
        ("best of group", xs(&|h| h.best), colour(0)),
        ("mean of group", xs(&|h| h.mean), colour(1)),
        ("best so far", best_so_far, colour(2)),
    ];
    lines_with_legend(&mut chart, series)?;
    Ok(())
}

/// An 800 × 480 white canvas writing to `path` (its folder created).
fn canvas(path: &Path) -> Result<DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>> {
    register_font();
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(err)?;
    }
    let root = BitMapBackend::new(path, (800, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    Ok(root)
}

/// `race.png`: the last race's entries, each as its running mean over the
/// blocks it was scored on (x: blocks), grey once retired or eliminated;
/// references dashed, survivors coloured, the incumbent thick.
pub fn race(dir: &Path, races: &[Race]) -> Result<()> {
    let Some(race) = races.last() else {
        return Ok(());
    };
    let path = dir.join("race.png");
    let root = canvas(&path)?;
    let n = race.config.max_blocks().max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "the race after {} round(s): running mean per entry",
                race.rounds
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(0.8..n + 0.2, 0.0..1.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_labels(race.config.max_blocks().max(1))
        .x_label_formatter(&iteration_label)
        .x_desc("seeds (blocks) scored")
        .y_desc("running mean of the validation score")
        .draw()
        .map_err(err)?;
    let grey = RGBColor(200, 200, 200);
    let mut alive = 0;
    // Out of the race first, so the survivors are drawn on top.
    let mut order: Vec<usize> = (0..race.entries.len()).collect();
    order.sort_by_key(|&i| race.entries[i].status == Status::Alive);
    for i in order {
        let e = &race.entries[i];
        let mut sum = 0.0;
        let pts: Vec<(f64, f64)> = e
            .scores
            .values()
            .enumerate()
            .map(|(k, v)| {
                sum += v;
                ((k + 1) as f64, sum / (k + 1) as f64)
            })
            .collect();
        let incumbent = race.incumbent == Some(i);
        let (color, width) = if incumbent {
            (colour(0), 4)
        } else if e.status == Status::Alive {
            alive += 1;
            (colour(1 + alive % 6), 2)
        } else {
            (grey, 1)
        };
        let style = color.stroke_width(width);
        if e.kind == Kind::Reference {
            let s = chart
                .draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))
                .map_err(err)?;
            s.label(format!("reference {}", e.label))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        } else {
            let s = chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(err)?;
            if incumbent {
                s.label("incumbent")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            }
        }
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 2, color.filled())))
            .map_err(err)?;
    }
    legend(&mut chart)?;
    root.present().map_err(err)
}

/// `search.png`: how much of each group was new.
fn search(dir: &Path, history: &[IterationRecord]) -> Result<()> {
    let n = history.len() as f64;
    let xs = |f: &dyn Fn(&IterationRecord) -> f64| -> Vec<(f64, f64)> {
        history.iter().map(|h| (h.iteration as f64, f(h))).collect()
    };
    let group = |h: &IterationRecord| h.candidates.len().max(1) as f64;
    let path = dir.join("search.png");
    let root = BitMapBackend::new(&path, (800, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (top, bottom) = root.split_vertically(320);
    let shares: [Series; 2] = [
        (
            "duplicates",
            xs(&|h| h.diversity.duplicates as f64 / group(h)),
            colour(1),
        ),
        (
            "operation on constants only",
            xs(&|h| h.diversity.constant_ops as f64 / group(h)),
            colour(3),
        ),
    ];
    let counts: [Series; 2] = [
        (
            "distinct formulas",
            xs(&|h| h.diversity.distinct as f64),
            colour(0),
        ),
        (
            "novel formulas",
            xs(&|h| h.diversity.novel as f64),
            colour(2),
        ),
    ];
    let ymax = history
        .iter()
        .map(|h| h.candidates.len() as f64)
        .fold(1.0, f64::max)
        + 0.5;
    for (area, caption, y, series, ytop) in [
        (&top, "share of each group", "share", shares, 1.0),
        (&bottom, "formulas per group", "formulas", counts, ymax),
    ] {
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(0.5..n + 0.5, 0.0..ytop)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(iteration_ticks(history.len()))
            .x_label_formatter(&iteration_label)
            .x_desc("outer iteration")
            .y_desc(y)
            .draw()
            .map_err(err)?;
        lines_with_legend(&mut chart, series)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `splits.png`: grouped bars, one group per split, one bar per row,
/// with a ±1 std whisker over seeds.
pub fn splits(dir: &Path, table: &Table) -> Result<()> {
    if table.rows.is_empty() {
        return Ok(());
    }
    let path = dir.join("splits.png");
    let root = canvas(&path)?;
    let splits = table.tests();
    let k = table.rows.len() as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption("final protocol: success per split", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(0.0..splits.len() as f64, 0.0..1.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(splits.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let i = (*x - 0.5).round();
            if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < splits.len() {
                splits[i as usize].to_string()
            } else {
                String::new()
            }
        })
        .y_desc("success")
        .draw()
        .map_err(err)?;
    for (ri, row) in table.rows.iter().enumerate() {
        let color = colour(ri);
        let w = 0.8 / k;
        let bars: Vec<Rectangle<(f64, f64)>> = splits
            .iter()
            .enumerate()
            .map(|(si, sp)| {
                let x0 = si as f64 + 0.1 + ri as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w * 0.9, row.mean(sp))], color.filled())
            })
            .collect();
        chart
            .draw_series(bars)
            .map_err(err)?
            .label(row.name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], color.filled()));
        for (si, sp) in splits.iter().enumerate() {
            let x = si as f64 + 0.1 + ri as f64 * w + w * 0.45;
            let (m, s) = (row.mean(sp), row.std(sp));
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, (m - s).max(0.0)), (x, (m + s).min(1.0))],
                    BLACK.stroke_width(1),
                )))
                .map_err(err)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iteration_ticks_are_integers_only() {
        assert_eq!(iteration_label(&3.0), "3");
        assert_eq!(iteration_label(&2.5), "");
        assert_eq!(iteration_label(&0.9999999999999), "1");
        assert_eq!(iteration_ticks(3), 4);
        assert_eq!(iteration_ticks(40), 13);
    }

    /// The baselines appear on the validation chart as lines of their own
    /// colours, apart from the search's series.
    #[test]
    fn references_are_drawn_on_the_validation_chart() {
        register_font();
        let history: Vec<IterationRecord> = (1..=3)
            .map(|i| IterationRecord {
                iteration: i,
                start: super::super::Start::Initial,
                candidates: Vec::new(),
                best: [0.6, 0.3, 0.5][i - 1],
                mean: 0.1 * i as f64,
                group_mean: 0.1,
                diversity: Default::default(),
                update: Default::default(),
                race_runs: Vec::new(),
                outcome: None,
                resumed_inner: 0,
                seconds: 0.0,
            })
            .collect();
        let reference = |name: &str, score| Reference {
            name: name.into(),
            score,
            runs: Vec::new(),
        };
        let (w, h) = VALIDATION_SIZE;
        let count = |refs: &[Reference]| {
            let mut buf = vec![0u8; (w * h * 3) as usize];
            {
                let root =
                    BitMapBackend::with_buffer(&mut buf, VALIDATION_SIZE).into_drawing_area();
                validation(&root, &history, refs).unwrap();
                root.present().unwrap();
            }
            let has = |c: RGBColor| {
                buf.chunks(3)
                    .filter(|p| p[0] == c.0 && p[1] == c.1 && p[2] == c.2)
                    .count()
            };
            (has(colour(3)), has(colour(4)), has(colour(0)))
        };
        let (a, b, search) = count(&[reference("outcome", 0.1), reference("avg", 0.7)]);
        // A dashed line across the chart: hundreds of pixels each.
        assert!(a > 300 && b > 300, "{a} {b}");
        assert!(search > 100, "{search}");
        let (a, b, _) = count(&[]);
        assert_eq!((a, b), (0, 0));
    }

    /// The race's plot is written, survivors and references included.
    #[test]
    fn the_race_is_drawn() {
        let mut r = Race::new(
            super::super::race::RaceConfig::default(),
            &[("o".into(), "outcome".into(), String::new())],
        );
        let (p, _) = r.join("p", "p", "", Kind::Proposal, 1);
        for (i, b) in [(0, 0.1), (0, 0.2), (p, 0.3), (p, 0.5)] {
            let k = r.entries[i].scores.len();
            r.entries[i].scores.insert(k, b);
        }
        r.incumbent = Some(p);
        let dir = std::env::temp_dir().join(format!("derl-race-plot-{}", std::process::id()));
        race(&dir, std::slice::from_ref(&r)).unwrap();
        let png = std::fs::metadata(dir.join("race.png")).unwrap();
        assert!(png.len() > 1000, "{png:?}");
        race(&dir, &[]).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_palette_has_distinct_colours() {
        for i in 0..PALETTE.len() {
            for j in 0..i {
                assert_ne!(colour(i), colour(j), "{i} {j}");
            }
        }
    }
}
