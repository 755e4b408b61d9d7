//! "Watch the error fall": the error of every signal after each step
//! (start model → fitted → + effect 1 → …), as one table and one plot.

use crate::compare::report::{svg_plot, Axes, Series};
use crate::engine::Output;
use serde::Serialize;
use std::fmt::Write;

/// The errors after one step.
#[derive(Clone, Debug, Serialize)]
pub struct Step {
    /// What was done ("start model", "fitted (linear)", "+ Le(x)").
    pub(crate) label: String,
    /// Error per channel, dB.
    pub(crate) errors: Vec<(Output, f64)>,
}

/// The steps of a story.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Story {
    /// In order.
    pub steps: Vec<Step>,
    /// Noise floor per channel, dB (what cannot be explained).
    pub noise_floor: Vec<(Output, Option<f64>)>,
}

impl Story {
    /// Append a step.
    pub fn push(&mut self, label: impl Into<String>, errors: Vec<(Output, f64)>) {
        self.steps.push(Step {
            label: label.into(),
            errors,
        });
    }

    fn channels(&self) -> Vec<Output> {
        let mut v = Vec::new();
        for s in &self.steps {
            for (c, _) in &s.errors {
                if !v.contains(c) {
                    v.push(*c);
                }
            }
        }
        v
    }

    /// A plain-text table: one row per step, one column per channel (dB).
    pub fn table(&self) -> String {
        let chans = self.channels();
        let mut t = format!("{:32}", "step");
        for c in &chans {
            let _ = write!(t, "{:>14}", c.key());
        }
        t.push('\n');
        for s in &self.steps {
            let _ = write!(t, "{:32}", s.label);
            for c in &chans {
                match s.errors.iter().find(|(k, _)| k == c) {
                    Some((_, e)) => {
                        let _ = write!(t, "{:>11.1} dB", e);
                    }
                    None => t.push_str(&format!("{:>14}", "–")),
                }
            }
            t.push('\n');
        }
        if !self.noise_floor.is_empty() {
            let _ = write!(t, "{:32}", "(noise floor)");
            for c in &chans {
                match self
                    .noise_floor
                    .iter()
                    .find(|(k, _)| k == c)
                    .and_then(|(_, n)| *n)
                {
                    Some(n) => {
                        let _ = write!(t, "{:>11.1} dB", n);
                    }
                    None => t.push_str(&format!("{:>14}", "–")),
                }
            }
            t.push('\n');
        }
        t
    }

    /// An SVG plot: error (dB) against step number, one line per channel.
    pub fn svg(&self) -> String {
        let colors = ["#d33", "#36c", "#393", "#c90"];
        let chans = self.channels();
        let series: Vec<Series<'_>> = chans
            .iter()
            .enumerate()
            .map(|(k, c)| Series {
                label: c.key(),
                color: colors[k % colors.len()],
                points: self
                    .steps
                    .iter()
                    .enumerate()
                    .filter_map(|(i, s)| {
                        s.errors
                            .iter()
                            .find(|(x, _)| x == c)
                            .map(|(_, e)| (i as f64, e.max(-120.0)))
                    })
                    .collect(),
            })
            .collect();
        let labels: Vec<String> = self
            .steps
            .iter()
            .enumerate()
            .map(|(i, s)| format!("{i}: {}", s.label))
            .collect();
        let svg = svg_plot(
            &Axes {
                title: "watch the error fall (normalised RMS error per signal after each step)",
                x_label: "step",
                y_label: "error dB",
                log_x: false,
            },
            &series,
        );
        // The steps, named under the plot.
        format!(
            "{svg}<p class=\"steps\">steps: {}</p>",
            crate::report::html::escape(&labels.join(" · "))
        )
    }
}
