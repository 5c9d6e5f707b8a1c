//! Output paths: checked before any work starts, so a render is never lost to a typo in
//! `--out`; and when a write still fails at the end (the disk filled, the directory went),
//! what was made is saved where the user can find it, and the error says where.

use std::path::{Path, PathBuf};

/// Checks that `path` (given as `flag`) can be written as a file: its directory exists and
/// takes new files, and it is not a directory. Writes nothing that stays behind.
pub fn check_file(path: &Path, flag: &str) -> Result<(), String> {
    if path.is_dir() {
        return Err(format!("{flag} {}: is a directory; name a file in it", path.display()));
    }
    let dir = parent(path);
    check_dir(&dir, &format!("{flag} {}", path.display()))
}

/// Checks that `dir` (given as `flag`) is a directory that takes new files, or can be
/// created: the nearest existing ancestor must take new directories.
pub fn check_dir_or_creatable(dir: &Path, flag: &str) -> Result<(), String> {
    let what = format!("{flag} {}", dir.display());
    if dir.exists() && !dir.is_dir() {
        return Err(format!("{what}: is a file, not a directory"));
    }
    let mut existing = dir.to_path_buf();
    while !existing.exists() {
        match existing.parent() {
            Some(p) if !p.as_os_str().is_empty() => existing = p.to_path_buf(),
            _ => {
                existing = PathBuf::from(".");
                break;
            }
        }
    }
    if !existing.is_dir() {
        return Err(format!("{what}: {} is a file, so the directory cannot be made", existing.display()));
    }
    check_dir(&existing, &what)
}

fn parent(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn check_dir(dir: &Path, what: &str) -> Result<(), String> {
    if !dir.is_dir() {
        return Err(format!("{what}: the directory {} does not exist; create it or write elsewhere", dir.display()));
    }
    let probe = dir.join(format!(".kairos-write-check-{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(format!("{what}: cannot write in {}: {e}", dir.display())),
    }
}

/// Writes with `write`; if that fails, writes the same to a file of the same name in the
/// system's temporary directory and returns an error that names both.
pub fn write_or_rescue(path: &Path, write: &dyn Fn(&Path) -> Result<(), String>) -> Result<(), String> {
    let Err(first) = write(path) else { return Ok(()) };
    let name = path.file_name().map_or_else(|| "kairos-output".into(), |n| n.to_string_lossy().into_owned());
    let rescue = std::env::temp_dir().join(format!("kairos-rescued-{}-{name}", std::process::id()));
    match write(&rescue) {
        Ok(()) => Err(format!("{first}\n  the output was saved instead to {}", rescue.display())),
        Err(second) => Err(format!("{first}\n  saving it to {} failed too: {second}", rescue.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_directory_or_a_directory_as_file_is_refused() {
        let e = check_file(Path::new("/nonexistent/dir/x.png"), "--out").unwrap_err();
        assert!(e.contains("--out /nonexistent/dir/x.png") && e.contains("does not exist"), "{e}");
        let tmp = std::env::temp_dir();
        assert!(check_file(&tmp, "--report").unwrap_err().contains("is a directory"));
        check_file(&tmp.join("fine.json"), "--report").unwrap();
        check_file(Path::new("relative.png"), "--out").unwrap();
        check_dir_or_creatable(&tmp.join("new/deeper"), "--out").unwrap();
        let file = tmp.join(format!("kairos-outputs-test-{}", std::process::id()));
        std::fs::write(&file, "x").unwrap();
        assert!(check_dir_or_creatable(&file.join("sub"), "--out").unwrap_err().contains("is a file"));
        let _ = std::fs::remove_file(&file);
    }

    #[test]
    fn a_failed_write_is_saved_elsewhere_and_said() {
        let want = Path::new("/nonexistent/dir/img.pfm");
        let e = write_or_rescue(want, &|p| {
            if p.starts_with("/nonexistent") {
                Err(format!("{}: cannot write", p.display()))
            } else {
                std::fs::write(p, "data").map_err(|e| e.to_string())
            }
        })
        .unwrap_err();
        let saved = e.lines().last().unwrap().rsplit(' ').next().unwrap();
        assert_eq!(std::fs::read_to_string(saved).unwrap(), "data", "{e}");
        let _ = std::fs::remove_file(saved);
    }
}
