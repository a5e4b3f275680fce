//! Reading back what the H5MD writer wrote: its frames, its tables, and the particles of its
//! last frame.

use std::path::Path;
use std::sync::Arc;

use hdf5::types::FixedAscii;

use super::{Frame, GroupFrame, GroupLayout, H5mdError, Table};

/// Read back every frame of a file [`H5mdWriter`] wrote, for the groups and
/// extra elements of `layouts`.
///
/// [`H5mdWriter`]: super::h5md::H5mdWriter
pub fn read_frames(path: &Path, layouts: &[GroupLayout]) -> Result<Vec<Frame>, H5mdError> {
    let h5 = |source: hdf5::Error| H5mdError::Hdf5 {
        path: path.to_path_buf(),
        source: Arc::new(source),
    };
    let file = hdf5::File::open(path).map_err(h5)?;
    let mut frames: Vec<Frame> = Vec::new();
    for (gi, l) in layouts.iter().enumerate() {
        let base = format!("particles/{}", l.name);
        let steps: Vec<i64> = file
            .dataset(&format!("{base}/position/step"))
            .and_then(|d| d.read_raw())
            .map_err(h5)?;
        let times: Vec<f64> = file
            .dataset(&format!("{base}/position/time"))
            .and_then(|d| d.read_raw())
            .map_err(h5)?;
        let read = |elem: &str| -> Result<Vec<f64>, H5mdError> {
            file.dataset(&format!("{base}/{elem}/value"))
                .and_then(|d| d.read_raw::<f64>())
                .map_err(h5)
        };
        let ids: Vec<i64> = file
            .dataset(&format!("{base}/id/value"))
            .and_then(|d| d.read_raw())
            .map_err(h5)?;
        let pos = read("position")?;
        let vel = read("velocity")?;
        let extras: Vec<Vec<f64>> = l.extra.iter().map(|e| read(e)).collect::<Result<_, _>>()?;
        let n = l.slots;
        // Every length against the layout before any indexing, so that a
        // file of another layout (or a damaged one) is an error, not a panic.
        let count = if gi == 0 { steps.len() } else { frames.len() };
        let mut lengths = vec![
            ("position/step", steps.len(), count),
            ("position/time", times.len(), count),
            ("id/value", ids.len(), count * n),
            ("position/value", pos.len(), 2 * count * n),
            ("velocity/value", vel.len(), 2 * count * n),
        ];
        for (e, x) in l.extra.iter().zip(&extras) {
            lengths.push((e.as_str(), x.len(), count * n));
        }
        if let Some((what, got, want)) = lengths.into_iter().find(|&(_, g, w)| g != w) {
            return Err(H5mdError::Input {
                path: path.to_path_buf(),
                message: format!(
                    "{base}/{what} holds {got} values where {count} frames of {n} slots \
                     need {want}: the file does not match the layout it is read with (damaged, \
                     or written for another scene)"
                ),
            });
        }
        if gi == 0 {
            frames = steps
                .iter()
                .zip(&times)
                .map(|(&step, &time)| Frame {
                    step,
                    time,
                    groups: Vec::with_capacity(layouts.len()),
                })
                .collect();
        }
        for (k, f) in frames.iter_mut().enumerate() {
            let pair = |v: &[f64]| {
                (0..n)
                    .map(|s| [v[2 * (k * n + s)], v[2 * (k * n + s) + 1]])
                    .collect()
            };
            f.groups.push(GroupFrame {
                id: ids[k * n..(k + 1) * n].to_vec(),
                position: pair(&pos),
                velocity: pair(&vel),
                extra: extras
                    .iter()
                    .map(|x| x[k * n..(k + 1) * n].to_vec())
                    .collect(),
            });
        }
    }
    Ok(frames)
}

/// Read back the table `/observables/<name>` that [`H5mdWriter::write_table`] wrote.
///
/// [`H5mdWriter::write_table`]: super::h5md::H5mdWriter::write_table
pub fn read_table(path: &Path, name: &str) -> Result<Table, H5mdError> {
    let h5 = |source: hdf5::Error| H5mdError::Hdf5 {
        path: path.to_path_buf(),
        source: Arc::new(source),
    };
    let file = hdf5::File::open(path).map_err(h5)?;
    let ds = file.dataset(&format!("observables/{name}")).map_err(h5)?;
    let columns: Vec<String> = ds
        .attr("columns")
        .and_then(|a| a.read_raw::<FixedAscii<256>>())
        .map_err(h5)?
        .iter()
        .map(|s| s.as_str().to_owned())
        .collect();
    let shape = ds.shape();
    let flat: Vec<f64> = ds.read_raw().map_err(h5)?;
    let cols = columns.len();
    if shape.len() != 2 || shape[1] != cols || flat.len() != shape[0] * cols {
        return Err(H5mdError::Input {
            path: path.to_path_buf(),
            message: format!("table {name} has shape {shape:?} but {cols} column names"),
        });
    }
    Ok(Table {
        name: name.to_owned(),
        columns,
        rows: flat.chunks(cols.max(1)).map(<[f64]>::to_vec).collect(),
    })
}

/// One filled slot of a stored frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoredParticle {
    /// The particle's id (the scene's label).
    pub id: i64,
    /// Position.
    pub pos: [f64; 2],
    /// Diameter.
    pub diameter: f64,
    /// Species.
    pub species: i32,
}

/// The time of the last frame and the particles of group `group` in it.
pub fn read_last_particles(
    path: &Path,
    group: &str,
) -> Result<(f64, Vec<StoredParticle>), H5mdError> {
    let h5 = |source: hdf5::Error| H5mdError::Hdf5 {
        path: path.to_path_buf(),
        source: Arc::new(source),
    };
    let file = hdf5::File::open(path).map_err(h5)?;
    let base = format!("particles/{group}");
    let times: Vec<f64> = file
        .dataset(&format!("{base}/position/time"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let Some(&time) = times.last() else {
        return Ok((f64::NAN, Vec::new()));
    };
    let ids: Vec<i64> = file
        .dataset(&format!("{base}/id/value"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let pos: Vec<f64> = file
        .dataset(&format!("{base}/position/value"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let diameter: Vec<f64> = file
        .dataset(&format!("{base}/diameter"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let species: Vec<i32> = file
        .dataset(&format!("{base}/species"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let slots = diameter.len();
    let f = times.len() - 1;
    let mut out = Vec::new();
    for s in 0..slots {
        let id = ids[f * slots + s];
        if id >= 0 {
            let p = &pos[(f * slots + s) * 2..(f * slots + s) * 2 + 2];
            out.push(StoredParticle {
                id,
                pos: [p[0], p[1]],
                diameter: diameter[s],
                species: species[s],
            });
        }
    }
    Ok((time, out))
}
