//! Files that appear whole or not at all. Every writer in this crate writes under a temporary
//! name beside the final one (`NAME.PID.tmp`, or `NAME.PID.PART.tmp` for a side file) and renames
//! into place once the file is complete and synced. A file dropped before it is committed takes
//! its temporary with it, so an error anywhere (or a writer given up) leaves nothing behind; a
//! killed process leaves only `*.tmp` names, which `weft bake --resume` removes.

use std::fs::File;
use std::io::{self, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use crate::ExportError;

/// The temporary name a file is written under before it is renamed to `path`.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// The temporary name of a side file of `path` (`part` says what it holds).
fn side_path(path: &Path, part: &str) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}.{part}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// A file being written under its temporary name. `commit` renames it to its path; dropping it
/// uncommitted removes it.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts the file that will be `path`.
    pub fn create(path: &Path) -> Result<Self, ExportError> {
        Self::at(path, temporary_path(path))
    }

    /// Starts a side file of `path` that a writer fills and reads back before it commits `path`
    /// (positions before a header that needs their count): never committed, removed on drop.
    pub fn side(path: &Path, part: &str) -> Result<Self, ExportError> {
        Self::at(path, side_path(path, part))
    }

    fn at(path: &Path, tmp: PathBuf) -> Result<Self, ExportError> {
        let file = File::create(&tmp).map_err(|e| ExportError::io(path, e))?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(BufWriter::new(file)),
        })
    }

    /// The final path (errors name it).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary path (a side file is read back from here).
    pub fn temporary(&self) -> &Path {
        &self.tmp
    }

    fn writer(&mut self) -> &mut BufWriter<File> {
        self.file
            .as_mut()
            .expect("an atomic file is open until it is committed")
    }

    /// Writes `bytes`; an error names the final path.
    pub fn write_all(&mut self, bytes: &[u8]) -> Result<(), ExportError> {
        let result = self.writer().write_all(bytes);
        result.map_err(|e| ExportError::io(&self.path, e))
    }

    /// Runs `fill` on the buffered writer; an error names the final path.
    pub fn fill(
        &mut self,
        fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
    ) -> Result<(), ExportError> {
        let result = fill(self.writer());
        result.map_err(|e| ExportError::io(&self.path, e))
    }

    /// Flushes the buffer to the temporary file (a side file, before it is read back).
    pub fn flush(&mut self) -> Result<(), ExportError> {
        let result = self.writer().flush();
        result.map_err(|e| ExportError::io(&self.path, e))
    }

    /// Completes the file: `patch` may seek back and rewrite (a count in a header), then the
    /// file is synced and renamed to its path.
    pub fn commit_with(
        mut self,
        patch: impl FnOnce(&mut File) -> io::Result<()>,
    ) -> Result<(), ExportError> {
        let buffered = self.file.take().expect("committed once");
        let done = (|| {
            let mut file = buffered.into_inner().map_err(|e| e.into_error())?;
            patch(&mut file)?;
            file.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        // Renamed, the temporary is gone; else Drop removes it.
        if done.is_ok() {
            self.tmp = PathBuf::new();
        }
        done.map_err(|e| ExportError::io(&self.path, e))
    }

    /// Completes the file and renames it to its path.
    pub fn commit(self) -> Result<(), ExportError> {
        self.commit_with(|_| Ok(()))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        drop(self.file.take());
        if !self.tmp.as_os_str().is_empty() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Rewrites `bytes` at byte `offset` of `file` (a header field a writer learns last).
pub fn patch_at(file: &mut File, offset: u64, bytes: &[u8]) -> io::Result<()> {
    file.seek(io::SeekFrom::Start(offset))?;
    file.write_all(bytes)
}

/// Writes a whole file atomically: `fill` writes to a temporary file, which replaces `path` only
/// once it is complete and synced.
pub fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> Result<(), ExportError> {
    let mut file = AtomicFile::create(path)?;
    file.fill(fill)?;
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_committed_file_appears_whole_and_a_dropped_one_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bin");
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"0000rest").unwrap();
        assert!(!path.exists(), "nothing under the final name before commit");
        assert!(f.temporary().exists());
        f.commit_with(|file| patch_at(file, 0, b"head")).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"headrest");

        let other = dir.path().join("b.bin");
        let mut g = AtomicFile::create(&other).unwrap();
        g.write_all(b"half").unwrap();
        let side = AtomicFile::side(&other, "body").unwrap();
        let (tmp, side_tmp) = (g.temporary().to_path_buf(), side.temporary().to_path_buf());
        drop(side);
        drop(g);
        assert!(!other.exists() && !tmp.exists() && !side_tmp.exists());
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "only the committed file is left");
    }

    #[test]
    fn a_failed_commit_names_the_file_and_removes_its_temporary() {
        let dir = tempfile::tempdir().unwrap();
        // The final name is a non-empty folder: the rename fails.
        let path = dir.path().join("taken");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("x"), b"x").unwrap();
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"data").unwrap();
        let tmp = f.temporary().to_path_buf();
        let e = f.commit().unwrap_err().to_string();
        assert!(e.contains("taken"), "{e}");
        assert!(!tmp.exists());
    }
}
