//! Terminal progress bars for `voxflow run` and `voxflow info` (indicatif).
//!
//! Long kernels and readers report a fraction done (0..=1) through the evaluator's callback
//! (`Evaluator::on_progress`, the same one the editor draws on its nodes) or through
//! `LoadOptions::progress`. [`TermProgress`] turns those calls into one bar on stderr, labelled
//! with the node or file, and clears it when the work ends, so the command's own output stays
//! as it was. It draws only when both stdout and stderr are terminals ([`wanted`]): piped or
//! redirected output (batch jobs, `| jq`, log files) never sees a progress escape.

use std::io::IsTerminal;
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Steps of the bar (the fraction is shown in per mille).
const STEPS: u64 = 1000;

/// Whether to draw progress: stdout and stderr are both terminals, and `VOXFLOW_PROGRESS` is
/// not `0`.
pub fn wanted() -> bool {
    std::env::var_os("VOXFLOW_PROGRESS").is_none_or(|v| v != "0")
        && std::io::stdout().is_terminal()
        && std::io::stderr().is_terminal()
}

/// One progress bar for a sequence of labelled tasks (nodes of a run, or one file).
pub struct TermProgress {
    bar: ProgressBar,
    /// The task the bar shows now and the last fraction drawn for it.
    current: Mutex<Option<(String, u64)>>,
}

impl TermProgress {
    /// A bar on stderr when [`wanted`], else one that draws nothing.
    pub fn stderr() -> Self {
        Self::with_target(if wanted() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        })
    }

    /// A bar drawing to `target` (tests pass a recording terminal).
    pub fn with_target(target: ProgressDrawTarget) -> Self {
        let bar = ProgressBar::with_draw_target(Some(STEPS), target);
        bar.set_style(
            ProgressStyle::with_template("{bar:30} {percent:>3}% {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        TermProgress {
            bar,
            current: Mutex::new(None),
        }
    }

    /// Whether anything is drawn.
    pub fn is_hidden(&self) -> bool {
        self.bar.is_hidden()
    }

    /// `label` is `fraction` done. A new label restarts the bar; within one label the bar
    /// never moves back.
    pub fn update(&self, label: &str, fraction: f32) {
        let pos = (f64::from(fraction.clamp(0.0, 1.0)) * STEPS as f64).round() as u64;
        let Ok(mut cur) = self.current.lock() else {
            return;
        };
        match cur.as_mut() {
            Some((l, p)) if l == label => {
                if pos > *p {
                    *p = pos;
                    self.bar.set_position(pos);
                }
            }
            _ => {
                *cur = Some((label.to_string(), pos));
                self.bar.set_message(label.to_string());
                self.bar.reset_elapsed();
                self.bar.set_position(pos);
            }
        }
    }

    /// The last (label, per mille) shown.
    pub fn last(&self) -> Option<(String, u64)> {
        self.current.lock().ok().and_then(|c| c.clone())
    }

    /// Removes the bar from the terminal.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Drop for TermProgress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// A terminal that records what is written to it.
    #[derive(Debug, Default, Clone)]
    struct Recorder(Arc<Mutex<String>>);

    impl indicatif::TermLike for Recorder {
        fn width(&self) -> u16 {
            80
        }
        fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn write_line(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().push_str(&format!("{s}\n"));
            Ok(())
        }
        fn write_str(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().push_str(s);
            Ok(())
        }
        fn clear_line(&self) -> std::io::Result<()> {
            self.0.lock().unwrap().push_str("<clear>");
            Ok(())
        }
        fn flush(&self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn bar_follows_tasks_never_moves_back_and_clears() {
        let rec = Recorder::default();
        let p = TermProgress::with_target(ProgressDrawTarget::term_like_with_hz(
            Box::new(rec.clone()),
            255,
        ));
        assert!(!p.is_hidden());
        p.update("load a.nii", 0.25);
        p.update("load a.nii", 0.5);
        p.update("load a.nii", 0.4); // a stale report: ignored
        assert_eq!(p.last(), Some(("load a.nii".into(), 500)));
        p.update("isosurface", 0.1);
        assert_eq!(p.last(), Some(("isosurface".into(), 100)));
        p.update("isosurface", 1.0);
        p.finish();
        let out = rec.0.lock().unwrap().clone();
        assert!(out.contains("load a.nii"), "{out:?}");
        assert!(out.contains("isosurface"), "{out:?}");
        assert!(
            out.ends_with("<clear>"),
            "the bar is cleared at the end: {out:?}"
        );
    }

    #[test]
    fn hidden_bar_draws_nothing() {
        let p = TermProgress::with_target(ProgressDrawTarget::hidden());
        assert!(p.is_hidden());
        p.update("x", 0.5);
        assert_eq!(p.last(), Some(("x".into(), 500)));
    }
}
