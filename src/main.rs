use clap::Parser;

fn main() {
    keep_freed_memory();
    die_quietly_on_closed_pipe();
    quiet_runtime_dir();
    let cli = voxflow::cli::Cli::parse();
    std::process::exit(voxflow::cli::main_with(cli));
}

/// Asks glibc to keep freed memory for the next allocation instead of handing it back to the
/// kernel: blocks up to 32 MiB (glibc's largest threshold) come from the heap, the heap is
/// trimmed only when 256 MiB lie free at its top, and all threads share one arena (a worker
/// thread's arena gives whole 64 MiB heaps back when they fall empty). glibc's default moves
/// the mmap threshold as blocks are freed, so a mesh or slab buffer of a few MiB was at times
/// mapped afresh for every extraction and each page faulted again; in a VM whose balloon
/// reports free pages to the host those faults are several times slower, and come in phases.
/// MNI iso 170, repeated extractions (`voxflow bench isosurface`, 6 alternated rounds, medians):
/// one thread 20.3 → 18.9 ms, two 14.1 → 11.7; iso 120 15.5 → 12.3 and 9.5 → 7.7. A cold
/// `voxflow run` (MNI → iso 170 → PLY, 20 alternated runs) is no slower: 146 → 136 ms at one
/// thread, 135 → 128 at two. The filter, volume and mesh benches show no change beyond noise.
/// Where the user set glibc's malloc tunables or any `MALLOC_*` variable, theirs stand.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let user_set = std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("malloc"))
            || std::env::vars_os().any(|(k, _)| k.to_string_lossy().starts_with("MALLOC_"));
        if !user_set {
            // SAFETY: mallopt only sets three of glibc's allocator parameters; called before
            // any other thread exists. A refused value leaves glibc's default.
            unsafe {
                libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
                libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
                libc::mallopt(libc::M_ARENA_MAX, 1);
            }
        }
    }
}

/// `voxflow modules | head` closes the pipe early: Rust ignores SIGPIPE, so the next print
/// panicked (exit 101 with a backtrace). With the default action restored the process ends
/// quietly, as any Unix filter does.
fn die_quietly_on_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: restores the default action of one signal, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Without `XDG_RUNTIME_DIR` (a server, a container, `su`) the Vulkan drivers' Wayland
/// code prints "error: XDG_RUNTIME_DIR is invalid or not set in the environment." once per
/// instance, which headless runs then show twice before any real message. Where it is unset
/// or not a folder, it points at a private empty one (`$TMPDIR/voxflow-xdg-UID`, mode 700):
/// no Wayland display could have been reached without it anyway, so nothing changes but the
/// noise.
fn quiet_runtime_dir() {
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
        let ok = std::env::var_os("XDG_RUNTIME_DIR")
            .is_some_and(|d| !d.is_empty() && std::path::Path::new(&d).is_dir());
        if ok {
            return;
        }
        // SAFETY: getuid has no preconditions.
        let uid = unsafe { libc::getuid() };
        let dir = std::env::temp_dir().join(format!("voxflow-xdg-{uid}"));
        let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        // Only a folder of ours that no one else can enter.
        let private = std::fs::symlink_metadata(&dir).is_ok_and(|m| {
            use std::os::unix::fs::MetadataExt;
            m.is_dir() && m.uid() == uid && m.permissions().mode() & 0o077 == 0
        });
        if private {
            // SAFETY: called first thing in main, before any other thread exists.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}
