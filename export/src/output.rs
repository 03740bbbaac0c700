//! Where an output path really writes: a regular file (written beside itself as `<name>.partial` and
//! renamed over it when complete), a character device or FIFO (written straight through: no temporary file,
//! no rename, which would replace the device node or the pipe by a regular file), or something that cannot be
//! written safely (a folder, a path whose folder is missing, a block device, a socket), refused with the fix.
//! A symbolic link is followed to its target, so the link stays and its target is what gets replaced.

use std::path::{Path, PathBuf};

use crate::ExportError;

/// How an output path is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    /// A regular file (or none yet): written to `<target>.partial`, renamed to `target` when complete.
    File,
    /// A character device (`/dev/null`, a terminal) or a FIFO: written straight through, never seeked.
    Stream,
}

/// An output path with its symbolic links followed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutputTarget {
    /// The path that gets written: the given path, or the file its symbolic links lead to.
    pub target: PathBuf,
    /// How it is written.
    pub kind: OutputKind,
}

/// How many symbolic links are followed before giving up (Linux's own limit).
const MAX_LINKS: usize = 40;

/// Resolves `path` for writing: follows symbolic links (a dangling one to the file it names), and refuses a
/// folder, a missing parent folder, a block device or a socket with an error naming the path and the fix.
pub fn resolve_output(path: &Path) -> Result<OutputTarget, ExportError> {
    let refuse = |reason: String| ExportError::Output {
        path: path.to_path_buf(),
        reason,
    };
    // What is there, links followed by the kernel (which also knows /proc's links such as /dev/stdout).
    let meta = match std::fs::metadata(path) {
        Ok(meta) => meta,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return new_file(path, refuse),
        Err(e) => return Err(ExportError::io(path, "look up", e)),
    };
    let kind = meta.file_type();
    if kind.is_file() {
        let is_link = std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink());
        let target = if is_link {
            std::fs::canonicalize(path).map_err(|e| ExportError::io(path, "resolve", e))?
        } else {
            path.to_path_buf()
        };
        return Ok(OutputTarget {
            target,
            kind: OutputKind::File,
        });
    }
    if kind.is_dir() {
        return Err(refuse(format!(
            "it is a folder: give a file name in it, e.g. {}",
            path.join("run.mcap").display()
        )));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_char_device() || kind.is_fifo() {
            return Ok(OutputTarget {
                target: path.to_path_buf(),
                kind: OutputKind::Stream,
            });
        }
        let what = if kind.is_block_device() {
            "a block device"
        } else if kind.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        Err(refuse(format!(
            "it is {what}: write to a regular file, a character device or a FIFO"
        )))
    }
    #[cfg(not(unix))]
    Err(refuse(
        "it is not a regular file: write to a regular file".into(),
    ))
}

/// Nothing at `path`, or a dangling symbolic link: the file to create, its folder checked.
fn new_file(
    path: &Path,
    refuse: impl Fn(String) -> ExportError,
) -> Result<OutputTarget, ExportError> {
    let mut target = path.to_path_buf();
    let mut links = 0;
    while let Ok(meta) = std::fs::symlink_metadata(&target) {
        if !meta.file_type().is_symlink() {
            break;
        }
        links += 1;
        if links > MAX_LINKS {
            return Err(refuse(format!(
                "more than {MAX_LINKS} symbolic links (a loop?): point -o at the file itself"
            )));
        }
        let link = std::fs::read_link(&target)
            .map_err(|e| ExportError::io(&target, "read the symbolic link", e))?;
        target = match target.parent() {
            Some(parent) if link.is_relative() => parent.join(link),
            _ => link,
        };
    }
    if target.file_name().is_none() {
        return Err(refuse(
            "the path has no file name: add one, e.g. run.mcap".into(),
        ));
    }
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match std::fs::metadata(parent) {
        Ok(m) if m.is_dir() => Ok(OutputTarget {
            target,
            kind: OutputKind::File,
        }),
        Ok(_) => Err(refuse(format!(
            "{} is not a folder: choose an output path in an existing folder",
            parent.display()
        ))),
        Err(_) => Err(refuse(format!(
            "the folder {} does not exist: create it first (mkdir -p {}) or choose another output path",
            parent.display(),
            parent.display()
        ))),
    }
}

/// Whether two output paths write the same file: the same target once symbolic links are followed, compared
/// as canonical paths (and as the same inode when both exist, which also catches hard links).
pub fn same_output(a: &Path, b: &Path) -> bool {
    fn canonical(path: &Path) -> Option<PathBuf> {
        let target = resolve_output(path).map_or_else(|_| path.to_path_buf(), |t| t.target);
        if let Ok(c) = std::fs::canonicalize(&target) {
            return Some(c);
        }
        let name = target.file_name()?;
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        Some(std::fs::canonicalize(parent).ok()?.join(name))
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            if x.dev() == y.dev() && x.ino() == y.ino() {
                return true;
            }
        }
    }
    match (canonical(a), canonical(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_are_followed_and_folders_refused() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.mcap");
        assert_eq!(resolve_output(&file).unwrap().target, file);
        let missing = dir.path().join("no/such/a.mcap");
        let e = resolve_output(&missing).unwrap_err().to_string();
        assert!(
            e.contains("does not exist") && e.contains("mkdir -p"),
            "{e}"
        );
        let e = resolve_output(dir.path()).unwrap_err().to_string();
        assert!(e.contains("is a folder"), "{e}");
        let dangling = dir.path().join("dangling.mcap");
        #[cfg(unix)]
        std::os::unix::fs::symlink("sub/x.mcap", &dangling).unwrap();
        #[cfg(unix)]
        assert!(resolve_output(&dangling)
            .unwrap_err()
            .to_string()
            .contains("mkdir -p"));
        #[cfg(unix)]
        {
            let link = dir.path().join("link.mcap");
            std::os::unix::fs::symlink("a.mcap", &link).unwrap();
            let t = resolve_output(&link).unwrap();
            assert_eq!((t.target, t.kind), (file.clone(), OutputKind::File));
            assert!(same_output(&link, &file));
            assert!(!same_output(&link, &dir.path().join("b.mcap")));
            let t = resolve_output(Path::new("/dev/null")).unwrap();
            assert_eq!(t.kind, OutputKind::Stream);
            let looped = dir.path().join("loop");
            std::os::unix::fs::symlink("loop", &looped).unwrap();
            assert!(resolve_output(&looped).is_err());
        }
    }
}
