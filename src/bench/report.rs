//! How a bench command reports: prose for a person, or with `--json` one JSON object per figure
//! on standard output (the prose then goes to standard error), so that runs can be compared by a
//! program. Every object names the bench, the figure, its value and unit, and the machine's
//! thread count; extra fields say what was measured (resolution, method, gap size, …).

use std::fmt::Display;

/// A bench's output channel.
#[derive(Debug, Clone, Copy)]
pub struct Report {
    json: bool,
    bench: &'static str,
}

impl Report {
    pub fn new(bench: &'static str, json: bool) -> Self {
        Self { json, bench }
    }

    /// A line of prose: standard output, or standard error under `--json`.
    pub fn say(&self, text: impl Display) {
        if self.json {
            eprintln!("{text}");
        } else {
            println!("{text}");
        }
    }

    /// One figure, as a JSON line under `--json` (nothing otherwise: the prose carries it).
    /// `extra` is an object whose fields are added.
    pub fn figure(&self, figure: &str, value: f64, unit: &str, extra: serde_json::Value) {
        if self.json {
            println!("{}", figure_json(self.bench, figure, value, unit, extra));
        }
    }
}

/// The object of one figure: a non-finite value is `null`, `extra`'s fields are merged in.
fn figure_json(bench: &str, figure: &str, value: f64, unit: &str, extra: serde_json::Value) -> serde_json::Value {
    let threads = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let value = if value.is_finite() { serde_json::json!(value) } else { serde_json::Value::Null };
    let mut obj = serde_json::json!({ "bench": bench, "figure": figure, "value": value, "unit": unit, "threads": threads });
    if let (Some(o), serde_json::Value::Object(more)) = (obj.as_object_mut(), extra) {
        o.extend(more);
    }
    obj
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_object_has_the_bench_value_unit_threads_and_extras_and_nan_is_null() {
        let o = figure_json("bench-synth", "psnr", 37.5, "dB", serde_json::json!({"gap": 16, "method": "flow"}));
        assert_eq!((o["bench"].as_str(), o["figure"].as_str(), o["unit"].as_str()), (Some("bench-synth"), Some("psnr"), Some("dB")));
        assert_eq!((o["value"].as_f64(), o["gap"].as_u64(), o["method"].as_str()), (Some(37.5), Some(16), Some("flow")));
        assert!(o["threads"].as_u64().is_some_and(|t| t >= 1));
        assert!(figure_json("b", "f", f64::NAN, "", serde_json::Value::Null)["value"].is_null());
    }
}
