//! Reading input files: every file the library, `atx` and the Python
//! package read goes through [`read`] (or [`read_text`]), so every reader
//! treats a path the same way:
//!
//! * only a regular file is read (a symbolic link is followed to one); a
//!   FIFO, a device, a socket or a directory is refused with one line
//!   saying what it is, before it is opened, so that a FIFO cannot block
//!   and `/dev/zero` cannot fill memory;
//! * a file larger than the [`Limit`] of its kind is refused before it is
//!   read, and a file that grows past the limit while being read is
//!   refused once it passes it.
//!
//! The checks protect against mistakes and damage, not against another
//! process racing the reader (a regular file replaced by a FIFO between the
//! check and the open can still block the open). The limits, with the
//! other limits of the project, are in `docs/limits.md`.

use std::fs;
use std::io::{self, Read as _};
use std::path::Path;

/// The size limit of one kind of input file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limit {
    /// The kind of file, as errors name it (`"a map"`).
    pub what: &'static str,
    /// Most bytes.
    pub bytes: u64,
}

/// A map file: `crate::gridworld::MAX_MAP_BYTES` (16 MiB; a map at the
/// cell limit takes at most about 3 MB).
pub const MAP: Limit = Limit {
    what: "a map",
    bytes: crate::gridworld::MAX_MAP_BYTES as u64,
};
/// A task file, a map or a JSON MDP: 4 GiB, room for a JSON MDP at the
/// limit of 10^8 state-action pairs (`crate::mdp::MAX_STATE_ACTIONS`),
/// which takes at least about 18 bytes per pair. A map read as a task is
/// still held to [`MAP`]'s limit when it is parsed.
pub const TASK: Limit = Limit {
    what: "a task (a map or a JSON MDP)",
    bytes: 4 << 30,
};
/// A configuration (`figure8 --config`, a sweep file, a results
/// directory's `config.toml`, a sweep directory's `sweep.toml`): 16 MiB.
/// The shipped ones take about 3 KB.
pub const CONFIG: Limit = Limit {
    what: "a configuration",
    bytes: 16 << 20,
};
/// An action set (`learn --actions`, `sets/*.json`): 1 GiB, about ten
/// million actions at 100 bytes each.
pub const ACTION_SET: Limit = Limit {
    what: "an action set",
    bytes: 1 << 30,
};
/// A saved auxiliary solution (the Python package's
/// `AuxiliarySolution.save` and `load`, a numpy `.npz`): 1 GiB. Its values
/// take 4 bytes each, 400 MB at the limit of 10^8 values a solution holds;
/// the rest (the action space, the sets and how the run went) about 200
/// bytes per action of the space.
pub const SOLUTION: Limit = Limit {
    what: "a saved solution",
    bytes: 1 << 30,
};
/// A run file (`runs/<curve>/<i>.csv`): 16 MiB. A run has at most 100,001
/// checkpoints of at most about 40 bytes each.
pub(crate) const RUN: Limit = Limit {
    what: "a run file",
    bytes: 16 << 20,
};
/// A results directory's `manifest.sha256`: 256 MiB, a line of about 100
/// bytes for each of more than two million files.
pub(crate) const MANIFEST: Limit = Limit {
    what: "a manifest",
    bytes: 256 << 20,
};
/// A small record a command writes and reads back (`shard.json`, a sweep
/// cell's `summary.json`, `timings/*.json`): 16 MiB.
pub const RECORD: Limit = Limit {
    what: "a record",
    bytes: 16 << 20,
};

impl Limit {
    /// The limit in binary units: `16 MiB`, `4 GiB`.
    pub fn human(&self) -> String {
        human_bytes(self.bytes)
    }
}

/// `bytes` in binary units (`16 MiB`), exactly when it is a whole number
/// of them, else in bytes.
pub(crate) fn human_bytes(bytes: u64) -> String {
    for (unit, shift) in [("GiB", 30), ("MiB", 20), ("KiB", 10)] {
        if bytes >= 1 << shift && bytes.is_multiple_of(1 << shift) {
            return format!("{} {unit}", bytes >> shift);
        }
    }
    format!("{bytes} bytes")
}

/// What a file that is not a regular file is: `a FIFO`, `a directory`.
pub fn kind_of(meta: &fs::Metadata) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if meta.is_dir() {
        "a directory"
    } else if meta.is_file() {
        "a regular file"
    } else {
        "not a file"
    }
}

fn check(meta: &fs::Metadata, limit: &Limit) -> io::Result<()> {
    if !meta.is_file() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{}, not a regular file", kind_of(meta)),
        ));
    }
    too_large(meta.len(), limit)
}

fn too_large(bytes: u64, limit: &Limit) -> io::Result<()> {
    if bytes > limit.bytes {
        return Err(io::Error::new(
            io::ErrorKind::FileTooLarge,
            format!(
                "{bytes} bytes, over the limit of {} for {}",
                limit.human(),
                limit.what
            ),
        ));
    }
    Ok(())
}

/// Whether `bytes` bytes are within `limit`, with [`read`]'s error
/// otherwise (`... bytes, over the limit of 1 GiB for a saved solution`):
/// for a writer that must not write what its reader would refuse.
pub fn within(bytes: u64, limit: &Limit) -> io::Result<()> {
    too_large(bytes, limit)
}

/// The contents of the regular file at `path` (symbolic links followed),
/// at most `limit.bytes` long. Anything else is an error whose text says
/// what the file is (`a FIFO, not a regular file`) or how large (`... bytes,
/// over the limit of 16 MiB for a map`); a missing file keeps
/// [`io::ErrorKind::NotFound`].
pub fn read(path: &Path, limit: &Limit) -> io::Result<Vec<u8>> {
    check(&fs::metadata(path)?, limit)?;
    let file = fs::File::open(path)?;
    // What was opened, in case the path changed since.
    let meta = file.metadata()?;
    check(&meta, limit)?;
    let mut bytes = Vec::with_capacity(usize::try_from(meta.len()).unwrap_or(0));
    file.take(limit.bytes + 1).read_to_end(&mut bytes)?;
    too_large(bytes.len() as u64, limit)?;
    Ok(bytes)
}

/// [`read`], as UTF-8 text (an error of kind [`io::ErrorKind::InvalidData`]
/// otherwise).
pub fn read_text(path: &Path, limit: &Limit) -> io::Result<String> {
    String::from_utf8(read(path, limit)?)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "the file is not UTF-8 text"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: Limit = Limit {
        what: "a test file",
        bytes: 10,
    };

    #[test]
    fn only_regular_files_within_the_limit_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("f");
        fs::write(&file, "0123456789").unwrap();
        assert_eq!(read(&file, &SMALL).unwrap(), b"0123456789");
        fs::write(&file, "0123456789a").unwrap();
        let e = read(&file, &SMALL).unwrap_err();
        assert_eq!(
            e.to_string(),
            "11 bytes, over the limit of 10 bytes for a test file"
        );
        let e = read(dir.path(), &SMALL).unwrap_err();
        assert_eq!(e.to_string(), "a directory, not a regular file");
        let e = read(&dir.path().join("absent"), &SMALL).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::NotFound);
        fs::write(&file, b"\xff").unwrap();
        assert!(
            read_text(&file, &SMALL)
                .unwrap_err()
                .to_string()
                .contains("UTF-8")
        );
    }

    #[cfg(unix)]
    #[test]
    fn devices_fifos_and_links_to_them_are_refused_unopened() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("zero");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let e = read(&link, &SMALL).unwrap_err();
        assert_eq!(e.to_string(), "a device, not a regular file");
        let fifo = dir.path().join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            // Opening a FIFO without a writer would block: it is not opened.
            let e = read(&fifo, &SMALL).unwrap_err();
            assert_eq!(e.to_string(), "a FIFO, not a regular file");
        }
    }

    #[test]
    fn limits_read_in_binary_units() {
        assert_eq!(MAP.human(), "16 MiB");
        assert_eq!(TASK.human(), "4 GiB");
        assert_eq!(human_bytes(1536), "1536 bytes");
        assert_eq!(human_bytes(2048), "2 KiB");
    }

    /// Every limit above, for the table in `docs/limits.md`.
    const LIMITS: [Limit; 8] = [MAP, TASK, CONFIG, ACTION_SET, SOLUTION, RUN, MANIFEST, RECORD];

    /// docs/limits.md has a row for every file limit, with its value.
    #[test]
    fn the_documented_file_limits_are_the_limits() {
        let doc = include_str!("../../../docs/limits.md");
        for limit in LIMITS {
            let row = doc
                .lines()
                .find(|l| {
                    l.starts_with('|')
                        && l.contains(&format!("| {} |", limit.human()))
                        && l.contains(limit.what)
                })
                .unwrap_or_else(|| panic!("docs/limits.md: no row for {} of {}", limit.what, limit.human()));
            assert!(row.contains("bytes") || row.contains("iB"), "{row}");
        }
    }
}
