//! The atomic write every output file goes through: to `<name>.tmp` in the same
//! folder, closed, fsynced, renamed over `<name>`, then the folder fsynced.

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// Writes `bytes` to `path` atomically (temp file `<name>.tmp` in the same folder, fsync,
/// rename, fsync of the folder). On failure the temp file is removed and `path` untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path)?;
    let written = (|| -> Result<()> {
        let mut file =
            fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        file.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))?;
        file.sync_all()
            .with_context(|| format!("syncing {}", tmp.display()))?;
        Ok(())
    })();
    finish_atomic(path, &tmp, written)
}

/// Creates the HDF5 file `<path>.tmp`, lets `fill` write its content, closes it, then
/// moves it into place like [`write_atomic`]. If anything fails, `path` is untouched.
pub(super) fn write_h5_atomic(
    path: &Path,
    fill: impl FnOnce(&hdf5::File) -> Result<()>,
) -> Result<()> {
    let tmp = tmp_path(path)?;
    let written = (|| -> Result<()> {
        let h5 = super::h5::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        fill(&h5).with_context(|| format!("writing {}", tmp.display()))?;
        h5.close()
            .with_context(|| format!("closing {}", tmp.display()))?;
        fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .with_context(|| format!("syncing {}", tmp.display()))?;
        Ok(())
    })();
    finish_atomic(path, &tmp, written)
}

fn finish_atomic(path: &Path, tmp: &Path, written: Result<()>) -> Result<()> {
    let moved = written.and_then(|()| {
        fs::rename(tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
    });
    if let Err(e) = moved {
        let _ = fs::remove_file(tmp);
        return Err(e.context(format!("writing {}", path.display())));
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| {
            format!(
                "syncing folder {} after writing {}",
                dir.display(),
                path.display()
            )
        })
}

fn tmp_path(path: &Path) -> Result<PathBuf> {
    let Some(name) = path.file_name() else {
        bail!("{} has no file name", path.display());
    };
    let mut tmp = name.to_os_string();
    tmp.push(".tmp");
    Ok(path.with_file_name(tmp))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::h5::put_dataset;
    use crate::output::testing::{fields, names_in, scratch, CASE, GRID};
    use crate::output::{read_fields, Frame, Output};
    use ndarray::ArrayView;

    #[test]
    fn write_atomic_replaces_whole_files_and_fails_cleanly() {
        let dir = scratch("atomic");
        let path = dir.join("a.txt");
        write_atomic(&path, b"first version, long").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second");
        assert_eq!(names_in(&dir), ["a.txt"]);
        // renaming over a non-empty folder fails: the folder stays, no temp file is left
        let blocked = dir.join("blocked");
        fs::create_dir(&blocked).unwrap();
        fs::write(blocked.join("keep"), b"k").unwrap();
        let err = format!("{:#}", write_atomic(&blocked, b"x").unwrap_err());
        assert!(err.contains("blocked"), "{err}");
        assert_eq!(fs::read(blocked.join("keep")).unwrap(), b"k");
        assert_eq!(names_in(&dir), ["a.txt", "blocked"]);
        // a folder that does not exist: error naming the path
        assert!(write_atomic(&dir.join("no/such/b.txt"), b"x").is_err());
    }

    /// The flake this guards against: a process started while an HDF5 file is being
    /// written inherits its descriptor (HDF5 opens without close-on-exec), and with
    /// HDF5's file locking it kept the renamed file locked ("unable to lock file,
    /// errno = 11") until it exited. Reproduced deterministically with a child started
    /// inside `fill`; fails with `hdf5::File::open`, passes with `h5::open`.
    #[test]
    fn file_written_while_a_child_starts_reads_back() {
        let dir = scratch("atomic-h5-child");
        let path = dir.join("c.h5");
        let mut child = None;
        write_h5_atomic(&path, |h5| {
            put_dataset(h5, "a", ArrayView::from_shape(2, &[3.0, 4.0][..])?)?;
            child = Some(std::process::Command::new("sleep").arg("30").spawn()?);
            Ok(())
        })
        .unwrap();
        let mut child = child.unwrap();
        let read = crate::output::h5::open(&path).and_then(|h5| h5.dataset("a")?.read_raw::<f64>());
        let _ = child.kill();
        let _ = child.wait();
        assert_eq!(read.unwrap(), [3.0, 4.0]);
    }

    #[test]
    fn failed_hdf5_write_leaves_previous_file_intact() {
        let dir = scratch("atomic-h5");
        let path = dir.join("x.h5");
        let ones = [1.0, 1.0, 1.0];
        write_h5_atomic(&path, |h5| {
            put_dataset(h5, "a", ArrayView::from_shape(3, &ones[..])?)
        })
        .unwrap();
        // fails midway, after one dataset is written into the temp file
        let err = write_h5_atomic(&path, |h5| {
            put_dataset(h5, "a", ArrayView::from_shape(3, &[2.0, 2.0, 2.0][..])?)?;
            assert!(dir.join("x.h5.tmp").exists());
            bail!("simulated failure")
        })
        .unwrap_err();
        assert!(format!("{err:#}").contains("x.h5"));
        assert_eq!(names_in(&dir), ["x.h5"]);
        let h5 = crate::output::h5::open(&path).unwrap();
        assert_eq!(h5.dataset("a").unwrap().read_raw::<f64>().unwrap(), ones);
        drop(h5);
        // a failure before anything exists leaves no final file
        let fresh = dir.join("y.h5");
        assert!(write_h5_atomic(&fresh, |_| bail!("simulated failure")).is_err());
        assert_eq!(names_in(&dir), ["x.h5"]);

        // write_frame over an existing frame that cannot be written keeps the old one
        let mut out = Output::create(&dir, GRID, CASE, &[]).unwrap();
        let fl = fields(GRID, 0.0);
        let frame = Frame {
            step: 5,
            time: 0.1,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: None,
            particles: None,
            spheres: None,
        };
        let frame_path = out.write_frame(&frame).unwrap();
        let xdmf_before = fs::read(dir.join("fields.xdmf")).unwrap();
        fs::create_dir(dir.join("fields_000000005.h5.tmp")).unwrap(); // the temp file cannot be created
        let fl2 = fields(GRID, 9.0);
        let err = out
            .write_frame(&Frame {
                rho: &fl2.rho,
                time: 0.2,
                ..frame
            })
            .unwrap_err();
        assert!(format!("{err:#}").contains("fields_000000005.h5"));
        assert_eq!(read_fields(&frame_path).unwrap().2, fl.rho);
        assert_eq!(fs::read(dir.join("fields.xdmf")).unwrap(), xdmf_before);
    }
}
