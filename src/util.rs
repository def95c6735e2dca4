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
///
/// A symlink is written through: the rename goes onto the file it names (resolved by
/// [`resolve_write_target`]), with the temporary file beside that file so the rename stays on
/// its file system; a project linked into a work folder is saved into the real project, and
/// the link stays a link. An existing file's permissions are copied onto the temporary file
/// before the rename, so a `chmod 600` project stays private. What a rename cannot keep:
/// hard links (the target gets a new inode; other names of the old one keep the old
/// content), the owner when another user wrote it, and extended attributes.
/// The field writers (`io.save_field`) do the same through [`resolve_write_target`],
/// [`atomic_temp_path`] and [`replace_with`].
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let target = resolve_write_target(path);
    refuse_read_only(&target)?;
    let tmp = atomic_temp_path(&target)?;
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        replace_with(&tmp, &target)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// An existing file marked read-only (`chmod a-w`) is not replaced: a rename needs only the
/// folder to be writable, so an atomic write would otherwise go over the mark (as root too)
/// and replace a file the user had protected, such as a reference result.
pub fn refuse_read_only(target: &Path) -> std::io::Result<()> {
    match std::fs::metadata(target) {
        Ok(m) if m.is_file() && m.permissions().readonly() => Err(std::io::Error::new(
            std::io::ErrorKind::PermissionDenied,
            format!(
                "{} is read-only: not replaced (make it writable, or write elsewhere)",
                target.display()
            ),
        )),
        _ => Ok(()),
    }
}

/// The last step of an atomic write: gives the written temporary file `tmp` the permissions
/// of the file it replaces (when `target` exists; a new file keeps the umask's), then renames
/// it onto `target`. `target` should be [`resolve_write_target`]'s, and `tmp` in its folder.
pub fn replace_with(tmp: &Path, target: &Path) -> std::io::Result<()> {
    refuse_read_only(target)?;
    if let Ok(meta) = std::fs::metadata(target) {
        std::fs::set_permissions(tmp, meta.permissions())?;
    }
    std::fs::rename(tmp, target)
}

/// The file a write to `path` should replace: `path` itself unless it is a symlink, else the
/// file the chain of links ends at: the canonical path when that file exists, or, for a
/// dangling link, the path its last link names (so the write creates the file the link
/// points to, as `open` would). A loop or an unreadable link leaves `path` as given (the
/// rename then replaces the link, as before).
pub fn resolve_write_target(path: &Path) -> PathBuf {
    let is_link = |p: &Path| std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_symlink());
    if !is_link(path) {
        return path.to_path_buf();
    }
    if let Ok(real) = std::fs::canonicalize(path) {
        return real;
    }
    let mut p = path.to_path_buf();
    // 40: Linux's limit on links followed in one lookup (ELOOP).
    for _ in 0..40 {
        let Ok(next) = std::fs::read_link(&p) else {
            return path.to_path_buf();
        };
        p = match p.parent() {
            Some(dir) if next.is_relative() => dir.join(next),
            _ => next,
        };
        if !is_link(&p) {
            return p;
        }
    }
    path.to_path_buf()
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

    /// A project linked into a work folder is saved into the file the link names (the link
    /// stays a link), and a private file stays private (review17 D1).
    #[cfg(unix)]
    #[test]
    fn atomic_writes_go_through_symlinks_and_keep_the_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("voxflow-symlink-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("real")).unwrap();
        std::fs::create_dir_all(dir.join("work")).unwrap();
        let real = dir.join("real/p.ron");
        std::fs::write(&real, b"old").unwrap();
        std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o600)).unwrap();
        let link = dir.join("work/p.ron");
        std::os::unix::fs::symlink("../real/p.ron", &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        let mode = std::fs::metadata(&real).unwrap().permissions().mode() & 0o7777;
        assert_eq!(mode, 0o600, "mode {mode:o}");
        // No temporary file is left in either folder.
        for d in ["real", "work"] {
            let n = std::fs::read_dir(dir.join(d)).unwrap().count();
            assert_eq!(n, 1, "{d}");
        }
        // A dangling link creates the file it names.
        let dangling = dir.join("work/new.ron");
        std::os::unix::fs::symlink("../real/new.ron", &dangling).unwrap();
        write_atomic(&dangling, b"first").unwrap();
        assert!(std::fs::symlink_metadata(&dangling)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(dir.join("real/new.ron")).unwrap(), b"first");
        // A plain file keeps its mode too.
        let plain = dir.join("plain.ron");
        std::fs::write(&plain, b"old").unwrap();
        std::fs::set_permissions(&plain, std::fs::Permissions::from_mode(0o640)).unwrap();
        write_atomic(&plain, b"new").unwrap();
        let mode = std::fs::metadata(&plain).unwrap().permissions().mode() & 0o7777;
        assert_eq!(
            (std::fs::read(&plain).unwrap(), mode),
            (b"new".to_vec(), 0o640)
        );
        // A read-only file is not replaced, through a link neither (it had been, mode kept).
        std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o444)).unwrap();
        for p in [&real, &link] {
            let e = write_atomic(p, b"newer").unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::PermissionDenied);
            assert!(e.to_string().contains("read-only"), "{e}");
        }
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        assert_eq!(std::fs::read_dir(dir.join("real")).unwrap().count(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }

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

/// A number as a user reads it in text and CSV: the shortest digits that read back as the same
/// f64, in exponent form below 10⁻⁴ and from 10¹⁵ (`5.64254e-8`, not `0.000000` as `{:.6}`
/// gave, nor 40 digits of `300000000549775580000000000000000000000` as `{}` gives).
pub fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// [`num`] for a value read from a file, which most often held it as f32: a value that f32
/// holds exactly is written with f32's shortest digits (a pixdim of 1.2 is `1.2`, not its f64
/// widening `1.2000000476837158`: review 35); others as [`num`].
pub fn num_stored(v: f64) -> String {
    let f = v as f32;
    if v.is_finite() && f as f64 == v {
        if f != 0.0 && !(1e-4..1e15).contains(&f.abs()) {
            format!("{f:e}")
        } else {
            format!("{f}")
        }
    } else {
        num(v)
    }
}

#[cfg(test)]
mod num_tests {
    use super::{num, num_stored};

    #[test]
    fn stored_f32_values_read_as_written() {
        assert_eq!(num_stored(1.2f32 as f64), "1.2");
        assert_eq!(num_stored(1e-8f32 as f64), "1e-8");
        assert_eq!(num_stored(0.1), "0.1"); // an f64 f32 does not hold
        assert_eq!(num_stored(-3e38f32 as f64), "-3e38");
    }

    #[test]
    fn numbers_keep_their_digits_in_either_form() {
        assert_eq!(num(5.64254e-8), "5.64254e-8");
        assert_eq!(num(599.2757), "599.2757");
        assert_eq!(num(-3.000000054977558e38), "-3.000000054977558e38");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1e-4), "0.0001");
        assert_eq!(num(f64::NAN), "NaN");
        for v in [1e-300, 7.14124e-5, 123456.789, 4.514e20, -1e-40] {
            assert_eq!(num(v).parse::<f64>().unwrap(), v);
        }
    }
}
