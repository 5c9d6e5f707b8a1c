//! Charts for experiments, one series per scheduler: lines over a numeric sweep, grouped
//! bars over named conditions (legend beside the plot, so it covers no data). Drawn to SVG
//! with plotters and rasterised to PNG with resvg (system fonts for the labels).

use plotters::prelude::*;

#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

#[derive(Debug, Clone)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    /// Names for x = 0, 1, 2, … (a chart over named conditions).
    pub x_ticks: Option<Vec<String>>,
    pub series: Vec<Series>,
}

const COLOURS: [RGBColor; 8] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x7f, 0x7f, 0x7f),
];

impl Chart {
    /// The chart as an SVG document.
    pub fn svg(&self) -> Result<String, String> {
        if self.x_ticks.is_some() {
            return self.bars();
        }
        if let Some(scaled) = self.in_thousands() {
            return scaled.svg();
        }
        let pts = || self.series.iter().flat_map(|s| s.points.iter().copied());
        let fx = |x: f64| if self.log_x { x.max(1e-12).log10() } else { x };
        let fy = |y: f64| if self.log_y { y.max(1e-12).log10() } else { y };
        let (mut x0, mut x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(fx(p.0)), b.max(fx(p.0))));
        if !x0.is_finite() {
            return Err("nothing to chart".into());
        }
        if x1 <= x0 {
            (x0, x1) = (x0 - 0.5, x1 + 0.5);
        }
        if self.x_ticks.is_some() {
            (x0, x1) = (x0 - 0.5, x1 + 0.5);
        }
        let (y0, y1) = if self.log_y {
            let (lo, hi) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(fy(p.1)), b.max(fy(p.1))));
            (lo.floor(), if hi > lo.floor() { hi.ceil() } else { lo.floor() + 1.0 })
        } else {
            let y1 = pts().fold(0.0f64, |a, p| a.max(p.1)) * 1.1;
            (0.0, if y1 > 0.0 { y1 } else { 1.0 })
        };
        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, (720, 440)).into_drawing_area();
            let e = |e: &dyn std::fmt::Display| e.to_string();
            root.fill(&WHITE).map_err(|x| e(&x))?;
            let mut c = ChartBuilder::on(&root)
                .caption(&self.title, ("sans-serif", caption_size(&self.title, 720)))
                .margin(14)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|x| e(&x))?;
            let (log_x, log_y, ticks) = (self.log_x, self.log_y, self.x_ticks.clone());
            // A sweep over whole numbers (a depth, a node count) has ticks only there.
            let whole = !log_x && pts().all(|p| p.0.fract() == 0.0);
            let x_fmt = move |v: &f64| match &ticks {
                None if whole && (v - v.round()).abs() > 1e-6 => String::new(),
                Some(t) => {
                    let i = v.round();
                    if (v - i).abs() < 1e-6 && i >= 0.0 { t.get(i as usize).cloned().unwrap_or_default() } else { String::new() }
                }
                None if log_x => plain(10f64.powf(*v)),
                None => plain(*v),
            };
            let n_ticks = self.x_ticks.as_ref().map_or(10, |t| t.len() * 4 + 4);
            c.configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .x_labels(n_ticks)
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&|v| if log_y { plain(10f64.powf(*v)) } else { plain(*v) })
                .draw()
                .map_err(|x| e(&x))?;
            for (i, s) in self.series.iter().enumerate() {
                let col = COLOURS[i % COLOURS.len()];
                let points: Vec<(f64, f64)> = s.points.iter().map(|&(x, y)| (fx(x), fy(y))).collect();
                c.draw_series(LineSeries::new(points.clone(), col.stroke_width(2)))
                    .map_err(|x| e(&x))?
                    .label(s.name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
                c.draw_series(points.iter().map(|&p| Circle::new(p, 3, col.filled()))).map_err(|x| e(&x))?;
            }
            c.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|x| e(&x))?;
            root.present().map_err(|x| e(&x))?;
        }
        Ok(out)
    }
}

impl Chart {
    /// A linear axis whose values reach 10⁶ or more is read in a power of 10³ named in its
    /// label (`rays/s (×10⁶)`, ticks `20`, `40`), so that ticks stay plain numbers.
    fn in_thousands(&self) -> Option<Chart> {
        let top = self.series.iter().flat_map(|s| s.points.iter()).fold(0.0f64, |a, p| a.max(p.1.abs()));
        if self.log_y || !(top >= 1e6 && top.is_finite()) {
            return None;
        }
        let k = (top.log10() / 3.0).floor() as i32 * 3;
        let scale = 10f64.powi(k);
        let sup: String = k.to_string().chars().map(|c| "⁰¹²³⁴⁵⁶⁷⁸⁹".chars().nth(c.to_digit(10).unwrap_or(0) as usize).unwrap_or(c)).collect();
        let mut c = self.clone();
        c.y_label = format!("{} (×10{sup})", self.y_label);
        for s in &mut c.series {
            s.points.iter_mut().for_each(|p| p.1 /= scale);
        }
        Some(c)
    }

    /// Grouped bars: one group per named condition, one bar per series. On a log axis a
    /// value of zero or less has no bar (it has no place there); the axis spans the rest.
    fn bars(&self) -> Result<String, String> {
        let ticks = self.x_ticks.clone().unwrap_or_default();
        let shown = |y: f64| !self.log_y || y > 0.0;
        let fy = |y: f64| if self.log_y { y.log10() } else { y };
        let ys = || self.series.iter().flat_map(|s| s.points.iter()).filter(|p| shown(p.1)).map(|p| fy(p.1));
        let (lo, hi) = ys().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
        if !lo.is_finite() {
            return Err("nothing to chart".into());
        }
        let (y0, y1) = if self.log_y {
            (lo.floor(), if hi > lo.floor() { hi.ceil() } else { lo.floor() + 1.0 })
        } else {
            (0.0, if hi > 0.0 { hi * 1.1 } else { 1.0 })
        };
        let width = (130 * ticks.len() as u32).max(720) + 200;
        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, (width, 460)).into_drawing_area();
            let e = |e: &dyn std::fmt::Display| e.to_string();
            root.fill(&WHITE).map_err(|x| e(&x))?;
            let (plot, legend) = root.split_horizontally(width - 200);
            let mut c = ChartBuilder::on(&plot)
                .caption(&self.title, ("sans-serif", caption_size(&self.title, width - 200)))
                .margin(14)
                .x_label_area_size(50)
                .y_label_area_size(70)
                .build_cartesian_2d(-0.5..(ticks.len() as f64 - 0.5), y0..y1)
                .map_err(|x| e(&x))?;
            let log_y = self.log_y;
            let names = ticks.clone();
            let x_fmt = move |v: &f64| {
                let i = v.round();
                if (v - i).abs() < 1e-6 && i >= 0.0 { names.get(i as usize).cloned().unwrap_or_default() } else { String::new() }
            };
            c.configure_mesh()
                .disable_x_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .x_labels(ticks.len() * 4 + 4)
                .x_label_formatter(&x_fmt)
                .x_label_style(("sans-serif", 11))
                .y_label_formatter(&|v| if log_y { plain(10f64.powf(*v)) } else { plain(*v) })
                .draw()
                .map_err(|x| e(&x))?;
            let n = self.series.len().max(1) as f64;
            let w = 0.8 / n;
            for (k, s) in self.series.iter().enumerate() {
                let col = COLOURS[k % COLOURS.len()];
                let bars = s.points.iter().filter(|p| shown(p.1)).map(|&(x, y)| {
                    let left = x - 0.4 + k as f64 * w;
                    Rectangle::new([(left, y0), (left + w * 0.9, fy(y))], col.filled())
                });
                c.draw_series(bars).map_err(|x| e(&x))?;
            }
            for (k, s) in self.series.iter().enumerate() {
                let col = COLOURS[k % COLOURS.len()];
                let y = 40 + 22 * k as i32;
                legend.draw(&Rectangle::new([(10, y), (26, y + 12)], col.filled())).map_err(|x| e(&x))?;
                legend.draw(&Text::new(s.name.clone(), (32, y), ("sans-serif", 13))).map_err(|x| e(&x))?;
            }
            root.present().map_err(|x| e(&x))?;
        }
        Ok(out)
    }
}

/// A title's font size that fits it on a chart `width` pixels wide (a sans-serif letter is
/// about 0.55 of its size wide), 20 at most.
fn caption_size(title: &str, width: u32) -> u32 {
    let room = (width as f64 - 20.0) / 0.55;
    ((room / title.chars().count().max(1) as f64) as u32).clamp(9, 20)
}

/// A tick label: three significant digits as a plain number (`2.51`, `0.0063`, `12400`),
/// with an exponent only below 10⁻⁴ or from 10⁶ up.
pub fn plain(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !a.is_finite() {
        return format!("{v}");
    }
    if !(1e-4..1e6).contains(&a) {
        // `3.2e7`, `1e-6`: the mantissa's trailing zeros dropped.
        let s = format!("{v:.2e}");
        let (m, x) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') { m.trim_end_matches('0').trim_end_matches('.') } else { m };
        return format!("{m}e{x}");
    }
    let digits = (2 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

/// Rasterises an SVG document to PNG bytes.
pub fn png(svg: &str) -> Result<Vec<u8>, String> {
    let mut opt = resvg::usvg::Options::default();
    let db = opt.fontdb_mut();
    db.load_system_fonts();
    // The charts ask for `sans-serif`; name a face that Debian's fonts-dejavu provides, if
    // present (without any font the PNG has lines but no labels).
    if db.faces().any(|f| f.families.iter().any(|(n, _)| n == "DejaVu Sans")) {
        db.set_sans_serif_family("DejaVu Sans");
    }
    let tree = resvg::usvg::Tree::from_str(svg, &opt).map_err(|e| e.to_string())?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).ok_or("an empty chart")?;
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn conditions(second: f64) -> Chart {
        let s = |name: &str, ys: [f64; 3]| Series { name: name.into(), points: ys.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect() };
        Chart {
            title: "t".into(),
            x_label: "condition".into(),
            y_label: "ratio".into(),
            log_x: false,
            log_y: true,
            x_ticks: Some(vec!["a".into(), "b".into(), "c".into()]),
            series: vec![s("first-method", [1.0, 1.0, 1.0]), s("second-method", [0.5, second, 0.002])],
        }
    }

    #[test]
    fn conditions_are_grouped_bars_with_the_legend_beside_them() {
        let all = conditions(0.1).svg().unwrap();
        let one_zero = conditions(0.0).svg().unwrap();
        // A zero has no bar on a log axis; every other value has one.
        assert_eq!(all.matches("<rect").count(), one_zero.matches("<rect").count() + 1);
        for name in ["first-method", "second-method", "\na\n", "\nb\n", "\nc\n", "\n0.001\n", "\n1\n"] {
            assert!(all.contains(name), "{name} missing");
        }
        let exponent = |l: &str| l.split_once('e').is_some_and(|(m, x)| m.parse::<f64>().is_ok() && x.parse::<i32>().is_ok());
        assert!(!all.lines().any(exponent), "tick labels are plain numbers here");
        let nothing = Chart { series: vec![Series { name: "x".into(), points: vec![(0.0, 0.0)] }], ..conditions(0.1) };
        assert!(nothing.svg().is_err(), "a chart with no bar to draw is an error, not an empty axis");
    }

    #[test]
    fn a_sweep_over_whole_numbers_has_no_fractional_ticks() {
        let line = |xs: [f64; 3]| Chart {
            x_ticks: None,
            log_y: false,
            series: vec![Series { name: "m".into(), points: xs.iter().map(|&x| (x, 100.0 * x + 100.0)).collect() }],
            ..conditions(0.1)
        };
        let whole = line([0.0, 1.0, 2.0]).svg().unwrap();
        assert!(whole.contains("\n1\n") && !whole.contains("\n0.5\n"), "{whole}");
        assert!(line([0.0, 0.5, 2.0]).svg().unwrap().contains("\n0.5\n"), "a fractional sweep keeps its ticks");
    }

    #[test]
    fn large_values_are_read_in_a_power_of_a_thousand() {
        let chart = Chart {
            x_ticks: None,
            log_y: false,
            y_label: "rays/s".into(),
            series: vec![Series { name: "m".into(), points: vec![(1.0, 2.0e7), (2.0, 9.0e7)] }],
            ..conditions(0.1)
        };
        let svg = chart.svg().unwrap();
        assert!(svg.contains("rays/s (×10⁶)"), "{svg}");
        assert!(svg.contains("\n80\n") || svg.contains(">80<"), "ticks in millions: {svg}");
        let exponent = |l: &str| l.trim().split_once('e').is_some_and(|(m, x)| m.parse::<f64>().is_ok() && x.parse::<i32>().is_ok());
        assert!(!svg.lines().any(exponent), "no tick label has an exponent");
    }

    #[test]
    fn tick_labels_are_plain_numbers() {
        assert_eq!(plain(2.5118864), "2.51");
        assert_eq!(plain(0.0063095), "0.00631");
        assert_eq!(plain(12400.0), "12400");
        assert_eq!(plain(5.0), "5");
        assert_eq!(plain(0.25), "0.25");
        assert_eq!(plain(3.2e7), "3.2e7");
        assert_eq!(plain(1e-6), "1e-6");
        assert_eq!(plain(2.51e-5), "2.51e-5");
        assert_eq!(plain(-1.5), "-1.5");
    }
}
