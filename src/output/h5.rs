//! HDF5 helpers of the output files: scalar and string attributes, plain
//! datasets, and reading them back with their shape and type checked.

use anyhow::{ensure, Context, Result};
use hdf5::types::VarLenUnicode;
use ndarray::ArrayView;

/// Opens an HDF5 file for reading, without HDF5's file locking.
///
/// Every file of a run is written to `<name>.tmp` and renamed into place
/// ([`super::atomic`]), so a reader never sees a partial file and the lock adds
/// nothing. It does harm: HDF5 opens its files without close-on-exec, so a
/// process started while one is open (a sweep's run, a test's child) inherits the
/// descriptor with its `flock` and keeps the renamed file locked until it exits;
/// opening it then fails with "unable to lock file, errno = 11".
pub(crate) fn open(path: impl AsRef<std::path::Path>) -> hdf5::Result<hdf5::File> {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(path)
}

/// Creates (truncates) an HDF5 file, without HDF5's file locking (see [`open`]).
pub(super) fn create(path: impl AsRef<std::path::Path>) -> hdf5::Result<hdf5::File> {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .create(path)
}

pub(super) fn put_attr<T: hdf5::H5Type>(loc: &hdf5::Location, name: &str, value: &T) -> Result<()> {
    loc.new_attr::<T>()
        .create(name)
        .and_then(|a| a.write_scalar(value))
        .with_context(|| format!("attribute {name}"))
}

pub(super) fn put_str_attr(loc: &hdf5::Location, name: &str, value: &str) -> Result<()> {
    let value = to_varlen(value).with_context(|| format!("attribute {name}"))?;
    put_attr(loc, name, &value)
}

pub(super) fn to_varlen(s: &str) -> Result<VarLenUnicode> {
    s.parse::<VarLenUnicode>()
        .map_err(|e| anyhow::anyhow!("cannot store text as an HDF5 string: {e}"))
}

pub(super) fn put_dataset<T: hdf5::H5Type, D: ndarray::Dimension>(
    group: &hdf5::Group,
    name: &str,
    data: ArrayView<T, D>,
) -> Result<()> {
    group
        .new_dataset_builder()
        .with_data(data)
        .create(name)
        .with_context(|| format!("dataset {name}"))?;
    Ok(())
}

pub(super) fn get_attr<T: hdf5::H5Type>(loc: &hdf5::Location, name: &str) -> Result<T> {
    loc.attr(name)
        .and_then(|a| a.read_scalar::<T>())
        .with_context(|| format!("attribute {name}"))
}

pub(super) fn get_str_attr(loc: &hdf5::Location, name: &str) -> Result<String> {
    Ok(get_attr::<VarLenUnicode>(loc, name)?.as_str().to_string())
}

/// Reads an f64 dataset of exactly the shape `shape` as a flat C-order vector.
pub(super) fn get_f64_dataset(
    group: &hdf5::Group,
    name: &str,
    shape: &[usize],
) -> Result<Vec<f64>> {
    let ds = group
        .dataset(name)
        .with_context(|| format!("dataset {name}"))?;
    ensure!(
        ds.shape() == shape,
        "dataset {name} has shape {:?}, expected {shape:?}",
        ds.shape()
    );
    ensure!(ds.dtype()?.is::<f64>(), "dataset {name} is not f64");
    ds.read_raw::<f64>()
        .with_context(|| format!("dataset {name}"))
}
