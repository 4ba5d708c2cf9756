//! A minimal SVG canvas in world coordinates (metres, y up) mapped to pixels (y down).

use std::fmt::Write;

use nalgebra::Vector2;

/// How a shape is painted.
#[derive(Debug, Clone, PartialEq)]
pub struct Style {
    stroke: Option<(String, f64)>,
    fill: Option<(String, f64)>,
}

impl Style {
    /// Filled, no outline.
    pub fn fill(colour: &str, opacity: f64) -> Self {
        Self {
            stroke: None,
            fill: Some((colour.to_string(), opacity)),
        }
    }

    /// A line of the given width, no fill.
    pub fn stroke(colour: &str, width: f64) -> Self {
        Self {
            stroke: Some((colour.to_string(), width)),
            fill: None,
        }
    }

    /// An outline with a translucent fill of the same colour.
    pub fn outline(colour: &str, width: f64, fill_opacity: f64) -> Self {
        Self {
            stroke: Some((colour.to_string(), width)),
            fill: Some((colour.to_string(), fill_opacity)),
        }
    }

    fn attrs(&self) -> String {
        let mut s = String::new();
        match &self.fill {
            Some((c, o)) => {
                let _ = write!(s, r#" fill="{c}" fill-opacity="{o}""#);
            }
            None => s.push_str(r#" fill="none""#),
        }
        if let Some((c, w)) = &self.stroke {
            let _ = write!(s, r#" stroke="{c}" stroke-width="{w}""#);
        }
        s
    }
}

/// An SVG document being written, with the world-to-pixel map.
#[derive(Debug, Clone)]
pub struct Canvas {
    body: String,
    width: f64,
    height: f64,
    margin: f64,
    right: f64,
    min: Vector2<f64>,
    max: Vector2<f64>,
    scale: f64,
    /// Pixels per unit on the y axis (equal to `scale` for maps in metres).
    scale_y: f64,
    labels: (String, String),
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Canvas {
    /// A canvas of `width x height` pixels showing every point of `pts` with `pad` metres
    /// around, at one scale for both axes, with a panel of `right` pixels for the legend.
    pub fn fit(pts: &[Vector2<f64>], width: f64, height: f64, pad: f64, right: f64) -> Self {
        let mut min = Vector2::repeat(f64::INFINITY);
        let mut max = Vector2::repeat(f64::NEG_INFINITY);
        for p in pts.iter().filter(|p| p.x.is_finite() && p.y.is_finite()) {
            min = min.inf(p);
            max = max.sup(p);
        }
        if !min.x.is_finite() {
            min = Vector2::zeros();
            max = Vector2::repeat(1.0);
        }
        min -= Vector2::repeat(pad);
        max += Vector2::repeat(pad);
        let margin = 60.0;
        let plot_w = width - 2.0 * margin - right;
        let scale = (plot_w / (max.x - min.x)).min((height - 2.0 * margin) / (max.y - min.y));
        // Centre the extent in the drawing area.
        let extra = Vector2::new(
            (plot_w / scale - (max.x - min.x)) / 2.0,
            ((height - 2.0 * margin) / scale - (max.y - min.y)) / 2.0,
        );
        Self {
            body: String::new(),
            width,
            height,
            margin,
            right,
            min: min - extra,
            max: max + extra,
            scale,
            scale_y: scale,
            labels: ("x (m)".into(), "y (m)".into()),
        }
    }

    /// A chart canvas with independent scales on the two axes, showing `x_range` by `y_range`,
    /// with axis labels (for curves such as the constants of the paper's remark against N).
    pub fn chart(
        x_range: (f64, f64),
        y_range: (f64, f64),
        width: f64,
        height: f64,
        right: f64,
        labels: (&str, &str),
    ) -> Self {
        let margin = 60.0;
        let (min, max) = (
            Vector2::new(x_range.0, y_range.0),
            Vector2::new(x_range.1, y_range.1),
        );
        let span = |a: f64, b: f64| if b > a { b - a } else { 1.0 };
        Self {
            body: String::new(),
            width,
            height,
            margin,
            right,
            min,
            max,
            scale: (width - 2.0 * margin - right) / span(min.x, max.x),
            scale_y: (height - 2.0 * margin) / span(min.y, max.y),
            labels: (labels.0.into(), labels.1.into()),
        }
    }

    /// Pixel coordinates of a world point.
    pub fn px(&self, p: &Vector2<f64>) -> (f64, f64) {
        (
            self.margin + (p.x - self.min.x) * self.scale,
            self.height - self.margin - (p.y - self.min.y) * self.scale_y,
        )
    }

    fn points(&self, pts: &[Vector2<f64>]) -> String {
        pts.iter()
            .map(|p| {
                let (x, y) = self.px(p);
                format!("{x:.1},{y:.1}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// A dot of `r` pixels at `p`.
    pub fn dot(&mut self, p: &Vector2<f64>, r: f64, style: &Style) {
        let (x, y) = self.px(p);
        let _ = writeln!(
            self.body,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="{r}"{}/>"#,
            style.attrs()
        );
    }

    /// A closed polygon through world points.
    pub fn polygon(&mut self, pts: &[Vector2<f64>], style: &Style) {
        let _ = writeln!(
            self.body,
            r#"<polygon points="{}"{}/>"#,
            self.points(pts),
            style.attrs()
        );
    }

    /// An open line through world points.
    pub fn polyline(&mut self, pts: &[Vector2<f64>], style: &Style) {
        let _ = writeln!(
            self.body,
            r#"<polyline points="{}"{} stroke-linejoin="round"/>"#,
            self.points(pts),
            style.attrs()
        );
    }

    fn text(&mut self, x: f64, y: f64, size: f64, anchor: &str, text: &str) {
        let _ = writeln!(
            self.body,
            r#"<text x="{x:.1}" y="{y:.1}" font-family="sans-serif" font-size="{size}" text-anchor="{anchor}">{}</text>"#,
            escape(text)
        );
    }

    /// The frame of the plot with ticks and labels in metres on both axes.
    pub fn axes(&mut self) {
        let (w, h, m) = (self.width - self.right, self.height, self.margin);
        let _ = writeln!(
            self.body,
            r##"<rect x="{m}" y="{m}" width="{}" height="{}" fill="none" stroke="#444" stroke-width="1"/>"##,
            w - 2.0 * m,
            h - 2.0 * m
        );
        let (step_x, step_y) = if self.scale == self.scale_y {
            let span = (self.max.x - self.min.x).max(self.max.y - self.min.y);
            (nice_step(span / 8.0), nice_step(span / 8.0))
        } else {
            (
                nice_step((self.max.x - self.min.x) / 8.0),
                nice_step((self.max.y - self.min.y) / 8.0),
            )
        };
        let label = |v: f64, step: f64| {
            if step >= 1.0 {
                format!("{v:.0}")
            } else {
                let digits = (-step.log10()).ceil() as usize;
                format!("{v:.digits$}")
            }
        };
        let step = step_x;
        let mut v = (self.min.x / step).ceil() * step;
        while v <= self.max.x {
            let (x, _) = self.px(&Vector2::new(v, self.min.y));
            let _ = writeln!(
                self.body,
                r##"<polyline points="{x:.1},{} {x:.1},{}" stroke="#ddd" stroke-width="0.6"/>"##,
                m,
                h - m
            );
            self.text(x, h - m + 16.0, 11.0, "middle", &label(v, step));
            v += step;
        }
        let step = step_y;
        let mut v = (self.min.y / step).ceil() * step;
        while v <= self.max.y {
            let (_, y) = self.px(&Vector2::new(self.min.x, v));
            let _ = writeln!(
                self.body,
                r##"<polyline points="{m},{y:.1} {},{y:.1}" stroke="#ddd" stroke-width="0.6"/>"##,
                w - m
            );
            self.text(m - 6.0, y + 4.0, 11.0, "end", &label(v, step));
            v += step;
        }
        let (xl, yl) = (self.labels.0.clone(), escape(&self.labels.1));
        self.text(w / 2.0, h - m + 36.0, 13.0, "middle", &xl);
        let _ = writeln!(
            self.body,
            r#"<text x="16" y="{:.1}" font-family="sans-serif" font-size="13" text-anchor="middle" transform="rotate(-90 16 {:.1})">{yl}</text>"#,
            h / 2.0,
            h / 2.0
        );
    }

    /// A legend box in the panel right of the plot area.
    pub fn legend(&mut self, entries: &[(String, Style)]) {
        let (x0, y0) = (self.width - self.right - self.margin + 15.0, self.margin);
        let longest = entries.iter().map(|(l, _)| l.len()).max().unwrap_or(0) as f64;
        let _ = writeln!(
            self.body,
            r##"<rect x="{x0}" y="{y0}" width="{:.0}" height="{:.0}" fill="#fff" fill-opacity="0.85" stroke="#999"/>"##,
            40.0 + 6.6 * longest,
            10.0 + 18.0 * entries.len() as f64
        );
        for (i, (label, style)) in entries.iter().enumerate() {
            let y = y0 + 18.0 * (i as f64 + 1.0);
            if style.stroke.is_some() {
                let _ = writeln!(
                    self.body,
                    r#"<polyline points="{},{y:.1} {},{y:.1}"{}/>"#,
                    x0 + 8.0,
                    x0 + 28.0,
                    style.attrs()
                );
            } else {
                let _ = writeln!(
                    self.body,
                    r#"<rect x="{}" y="{:.1}" width="20" height="8"{}/>"#,
                    x0 + 8.0,
                    y - 4.0,
                    style.attrs()
                );
            }
            self.text(x0 + 34.0, y + 4.0, 12.0, "start", label);
        }
    }

    /// A title above the plot.
    pub fn title(&mut self, text: &str) {
        let (w, m) = (self.width - self.right, self.margin);
        self.text(w / 2.0, m - 20.0, 15.0, "middle", text);
    }

    /// The finished document.
    pub fn finish(self) -> String {
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"#fff\"/>\n{}</svg>\n",
            self.body,
            w = self.width,
            h = self.height
        )
    }
}

/// 1, 2 or 5 times a power of ten, at least `raw`.
fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|k| k * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps() {
        assert_eq!(nice_step(3.2), 5.0);
        assert_eq!(nice_step(0.9), 1.0);
        assert_eq!(nice_step(11.0), 20.0);
    }

    #[test]
    fn world_to_pixels_flips_y_and_escapes_text() {
        let c = Canvas::fit(
            &[Vector2::new(0.0, 0.0), Vector2::new(10.0, 10.0)],
            300.0,
            200.0,
            0.0,
            100.0,
        );
        // 80 px of drawing area for 10 m: (0, 0) is the bottom-left corner of the area.
        assert_eq!(c.px(&Vector2::new(0.0, 0.0)), (60.0, 140.0));
        assert_eq!(c.px(&Vector2::new(10.0, 10.0)), (140.0, 60.0));
        let mut c = c;
        c.title("a < b & c");
        assert!(c.finish().contains("a &lt; b &amp; c"));
    }
}
