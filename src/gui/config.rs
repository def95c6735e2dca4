//! The editor's small settings file: recent projects, one path a line, under
//! `$XDG_CONFIG_HOME/voxflow/recent.txt` (or `~/.config/voxflow/recent.txt`). Failures to
//! read or write it are ignored: it is a convenience, never a reason to fail.

use std::path::{Path, PathBuf};

/// How many recent projects are remembered.
pub const MAX_RECENT: usize = 10;

/// The settings folder, if a home or XDG folder is known.
pub fn config_dir() -> Option<PathBuf> {
    if let Some(x) = std::env::var_os("XDG_CONFIG_HOME").filter(|x| !x.is_empty()) {
        return Some(PathBuf::from(x).join("voxflow"));
    }
    std::env::var_os("HOME")
        .filter(|h| !h.is_empty())
        .map(|h| PathBuf::from(h).join(".config").join("voxflow"))
}

/// Recent projects, newest first, from `dir` (the settings folder).
pub fn read_recent(dir: Option<&Path>) -> Vec<PathBuf> {
    let Some(dir) = dir else {
        return vec![];
    };
    std::fs::read_to_string(dir.join("recent.txt"))
        .map(|t| {
            t.lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .map(PathBuf::from)
                .take(MAX_RECENT)
                .collect()
        })
        .unwrap_or_default()
}

/// Puts `project` first in the recent list and writes it (errors ignored).
pub fn add_recent(dir: Option<&Path>, recent: &mut Vec<PathBuf>, project: &Path) {
    let p = std::fs::canonicalize(project).unwrap_or_else(|_| project.to_path_buf());
    recent.retain(|r| *r != p);
    recent.insert(0, p);
    recent.truncate(MAX_RECENT);
    if let Some(dir) = dir {
        let text: String = recent
            .iter()
            .map(|r| format!("{}\n", r.display()))
            .collect();
        let _ = std::fs::create_dir_all(dir);
        let _ = crate::util::write_atomic(&dir.join("recent.txt"), text.as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_list_round_trips_and_ignores_missing_files() {
        let dir = std::env::temp_dir().join(format!("voxflow-recent-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(read_recent(Some(&dir)).is_empty());
        let mut r = vec![];
        add_recent(Some(&dir), &mut r, Path::new("/a.ron"));
        add_recent(Some(&dir), &mut r, Path::new("/b.ron"));
        add_recent(Some(&dir), &mut r, Path::new("/a.ron"));
        assert_eq!(
            read_recent(Some(&dir)),
            vec![PathBuf::from("/a.ron"), PathBuf::from("/b.ron")]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
