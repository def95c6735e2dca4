//! Small helpers shared across the crate.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The temporary file an atomic write of `path` goes through, `.NAME.tmpPID` beside it (same
/// folder, so the final rename stays on one file system). Stale ones of earlier runs are swept
/// first (see [`sweep_stale_temps`]). Used by [`write_atomic`] and by the field writers.
pub fn atomic_temp_path(path: &Path) -> std::io::Result<PathBuf> {
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other(format!("{} has no file name", path.display())))?;
    sweep_stale_temps(path);
    Ok(path.with_file_name(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Removes the temporary siblings `.NAME.tmp<PID>` of `path` that a process killed in the
/// middle of an atomic write (Ctrl-C, OOM) left behind, when that process is no longer
/// running: on Linux, when `/proc/<PID>` is absent. Elsewhere nothing is removed (no portable
/// way to tell a dead writer from a live one), nor a file of this process or of a PID that
/// is running again (a reused PID keeps the file: the safe side). Returns how many it removed.
pub fn sweep_stale_temps(path: &Path) -> usize {
    if !cfg!(target_os = "linux") || !Path::new("/proc/self").exists() {
        return 0;
    }
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return 0;
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let prefix = format!(".{name}.tmp");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let own = std::process::id();
    let mut removed = 0;
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(pid) = file
            .to_str()
            .and_then(|f| f.strip_prefix(&prefix))
            .filter(|p| !p.is_empty() && p.bytes().all(|c| c.is_ascii_digit()))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let is_file = e.file_type().is_ok_and(|t| t.is_file());
        if pid != own
            && is_file
            && !Path::new(&format!("/proc/{pid}")).exists()
            && std::fs::remove_file(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed and
/// synced, then renamed over the target, so a crash never leaves a half-written file (and
/// the temporary files of killed runs are swept on the next write).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = atomic_temp_path(path)?;
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Converts a byte offset in `text` to a 1-based `(line, column)` (column in characters).
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// CPU time of the whole process (all threads) in nanoseconds, `None` where it cannot be
/// read. `clock_gettime(CLOCK_PROCESS_CPUTIME_ID)`: the kernel adds the running threads'
/// current slices on each query, so a short call on one thread is measured (`/proc` schedstat
/// had read 0 for one-thread extractions that never left the CPU, and `/proc/self/stat`
/// counts 10 ms ticks).
pub fn process_cpu_ns() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `t` is a valid timespec to write; the clock id is a constant.
        let r = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
        (r == 0).then(|| t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

#[cfg(test)]
mod tests {

    /// A busy loop of ~30 ms on this one thread is measured as such (schedstat had read 0).
    #[test]
    fn process_cpu_time_counts_a_short_busy_call() {
        let (Some(a), t) = (process_cpu_ns(), std::time::Instant::now()) else {
            return; // no such clock on this platform
        };
        let mut x = 0u64;
        while t.elapsed() < std::time::Duration::from_millis(30) {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let used = (process_cpu_ns().unwrap() - a) as f64 / 1e6;
        let wall = t.elapsed().as_secs_f64() * 1e3;
        assert!(
            used > 5.0 && used < wall + 50.0,
            "{used} ms of CPU in {wall} ms"
        );
    }

    use super::*;

    #[test]
    fn atomic_writes_sweep_the_temp_files_of_dead_writers() {
        let dir = std::env::temp_dir().join(format!("voxflow-sweep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("x.ron");
        // PIDs above Linux's pid_max (2²²) never run; PID 1 always does.
        let dead = [".x.ron.tmp999999999", ".x.ron.tmp4194305"];
        let keep = [
            ".x.ron.tmp1".to_string(),
            format!(".x.ron.tmp{}", std::process::id()), // ours: in use
            ".y.ron.tmp999999999".to_string(),           // another file's
            ".x.ron.tmpabc".to_string(),                 // not a PID
            ".x.ron.tmp".to_string(),
        ];
        for f in dead
            .iter()
            .map(|s| s.to_string())
            .chain(keep.iter().cloned())
        {
            std::fs::write(dir.join(f), b"partial").unwrap();
        }
        write_atomic(&target, b"new").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        let mut want: Vec<String> = keep
            .iter()
            .filter(|k| !k.ends_with(&std::process::id().to_string()))
            .cloned()
            .chain(["x.ron".to_string()])
            .collect();
        if !cfg!(target_os = "linux") {
            want.extend(dead.iter().map(|s| s.to_string()));
        }
        want.sort();
        assert_eq!(left, want);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
