//! The FROG HDF5 dataset (SPEC section 2).

use super::{h5, RawArray, ReadError};
use frog_core::{PerScan, Point};
use std::path::{Path, PathBuf};

/// Which scans of a dataset to evaluate, by its optional `split` array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// `split == 0`.
    Train,
    /// `split == 1`.
    Validation,
    /// Every scan (no `split` array needed).
    All,
}

/// What the evaluator needs from a dataset: ground-truth centres per scan and
/// the optional split labels.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub path: PathBuf,
    /// Person centres (columns 0 and 1 of `circles`) per scan.
    pub ground_truth: PerScan<Point>,
    /// Per-scan `split` labels (0 train, 1 validation), when the file has them.
    pub split: Option<Vec<u8>>,
}

impl Dataset {
    /// Number of scans.
    pub fn num_scans(&self) -> usize {
        self.ground_truth.num_scans()
    }

    /// Indices of the scans belonging to `split`.
    pub fn scans_in(&self, split: Split) -> Result<Vec<usize>, ReadError> {
        let label = match split {
            Split::All => return Ok((0..self.num_scans()).collect()),
            Split::Train => 0,
            Split::Validation => 1,
        };
        let labels = self.split.as_ref().ok_or_else(|| ReadError::MissingArray {
            path: self.path.clone(),
            array: "split".into(),
            expected: "uint8 (N,) with 0 train, 1 validation; use --split all for files without it"
                .into(),
        })?;
        Ok(labels
            .iter()
            .enumerate()
            .filter(|(_, &l)| l == label)
            .map(|(i, _)| i)
            .collect())
    }
}

/// Every array of a FROG dataset, as stored (for `frog_py.read_dataset`).
#[derive(Debug, Clone)]
pub struct DatasetArrays {
    /// `(N, W)` ranges, row-major.
    pub scans: Vec<f32>,
    pub num_beams: usize,
    pub timestamps: Vec<f64>,
    /// `(M, 6)` annotation rows, row-major.
    pub circles: Vec<f32>,
    pub circle_idx: Vec<u32>,
    pub circle_num: Vec<u32>,
    pub split: Option<Vec<u8>>,
}

const CIRCLES: &str = "float32 (M, 6): x, y, radius, distance, angle, half-angle";
const INDEX: &str = "uint32 (N,): first row of `circles` for each scan";
const COUNT: &str = "uint32 (N,): number of `circles` rows for each scan";

/// Reads and validates the annotation arrays of a FROG dataset (the `scans`
/// array itself is never read, so this is fast on big files).
pub fn read_dataset(path: &Path) -> Result<Dataset, ReadError> {
    let file = h5::open(path)?;
    Ok(read_annotations(&file, path)?.dataset)
}

/// The validated annotation arrays, as stored and as per-scan ground truth.
struct Annotations {
    dataset: Dataset,
    circles: Vec<f32>,
    idx: Vec<u64>,
    num: Vec<u64>,
}

fn read_annotations(file: &hdf5::File, path: &Path) -> Result<Annotations, ReadError> {
    let circles = read_circles(file, path)?;
    let (idx, num) = read_layout(file, path)?;
    let split = read_split(file, path, idx.len())?;
    let points: Vec<Point> = circles
        .chunks_exact(6)
        .map(|r| Point { x: r[0], y: r[1] })
        .collect();
    let ground_truth =
        PerScan::from_idx_num(points, &idx, &num).map_err(|e| ReadError::InvalidValue {
            path: path.into(),
            array: "circle_idx/circle_num".into(),
            detail: format!(
                "{e} (the file is damaged or its layout arrays do not match `circles`)"
            ),
        })?;
    Ok(Annotations {
        dataset: Dataset {
            path: path.into(),
            ground_truth,
            split,
        },
        circles,
        idx,
        num,
    })
}

/// Reads every array of a FROG dataset, validated as [`read_dataset`] does.
pub fn read_dataset_arrays(path: &Path) -> Result<DatasetArrays, ReadError> {
    let file = h5::open(path)?;
    let Annotations {
        dataset,
        circles,
        idx,
        num,
    } = read_annotations(&file, path)?;
    let n = dataset.num_scans();
    let scans = h5::read_shaped(
        &file,
        path,
        "scans",
        "float32 (N, W) ranges in metres",
        &format!("({n}, W): one row of ranges per scan"),
        |s| s.len() == 2 && s[0] == n,
    )?;
    let num_beams = scans.shape[1];
    let scans = scans.into_f32(path, "scans")?;
    let timestamps = h5::read_shaped(
        &file,
        path,
        "timestamps",
        "float64 (N,) seconds since the Unix epoch",
        &format!("({n},): one entry per scan"),
        |s| s == [n],
    )?;
    timestamps.expect_1d(path, "timestamps", Some(n))?;
    let timestamps = timestamps.into_f64(path, "timestamps")?;
    Ok(DatasetArrays {
        scans,
        num_beams,
        timestamps,
        circles,
        circle_idx: idx.into_iter().map(|v| v as u32).collect(),
        circle_num: num.into_iter().map(|v| v as u32).collect(),
        split: dataset.split,
    })
}

fn read_circles(file: &hdf5::File, path: &Path) -> Result<Vec<f32>, ReadError> {
    let circles = h5::read_shaped(file, path, "circles", CIRCLES, "(M, 6)", |s| {
        (s.len() == 2 && s[1] == 6) || s == [0]
    })?;
    let empty = circles.is_empty() && circles.shape.len() == 1;
    if !(empty || circles.shape.len() == 2 && circles.shape[1] == 6) {
        return Err(ReadError::WrongShape {
            path: path.into(),
            array: "circles".into(),
            found: circles.shape.clone(),
            expected: "(M, 6)".into(),
        });
    }
    let values = circles.into_f32(path, "circles")?;
    // The centres must be valid (the same rule as `frog_py`'s ground truth).
    frog_core::scans::points_from_rows(&values, 6).map_err(|e| ReadError::InvalidValue {
        path: path.into(),
        array: "circles".into(),
        detail: e.to_string(),
    })?;
    Ok(values)
}

fn read_layout(file: &hdf5::File, path: &Path) -> Result<(Vec<u64>, Vec<u64>), ReadError> {
    let idx = h5::read_shaped(
        file,
        path,
        "circle_idx",
        INDEX,
        "a one-dimensional array",
        |s| s.len() == 1,
    )?;
    idx.expect_1d(path, "circle_idx", None)?;
    let n = idx.shape[0];
    if n == 0 {
        return Err(ReadError::InvalidValue {
            path: path.into(),
            array: "circle_idx".into(),
            detail: "the dataset has no scans; expected at least one".into(),
        });
    }
    let num = h5::read_shaped(
        file,
        path,
        "circle_num",
        COUNT,
        &format!("({n},): one entry per scan"),
        |s| s == [n],
    )?;
    num.expect_1d(path, "circle_num", Some(n))?;
    Ok((
        idx.into_index(path, "circle_idx")?,
        num.into_index(path, "circle_num")?,
    ))
}

fn read_split(file: &hdf5::File, path: &Path, n: usize) -> Result<Option<Vec<u8>>, ReadError> {
    if !h5::has(file, "split") {
        return Ok(None);
    }
    let split: RawArray = h5::read_shaped(
        file,
        path,
        "split",
        "uint8 (N,)",
        &format!("({n},): one entry per scan"),
        |s| s == [n],
    )?;
    split.expect_1d(path, "split", Some(n))?;
    let values = split.into_index(path, "split")?;
    if let Some(i) = values.iter().position(|&v| v > 1) {
        return Err(ReadError::InvalidValue {
            path: path.into(),
            array: "split".into(),
            detail: format!(
                "entry {i} is {}, expected 0 (train) or 1 (validation)",
                values[i]
            ),
        });
    }
    Ok(Some(values.into_iter().map(|v| v as u8).collect()))
}

/// Rows per `scans` chunk in the files this crate writes.
pub const SCAN_CHUNK_ROWS: usize = 256;

/// The `scans` dataset of `n` scans of `w` beams: chunked by rows, shuffle
/// + deflate(1) as FROG's files are (contiguous when empty).
fn create_scans(file: &hdf5::File, n: usize, w: usize) -> hdf5::Result<hdf5::Dataset> {
    let builder = file.new_dataset::<f32>().shape((n, w));
    if n > 0 && w > 0 {
        builder
            .chunk((n.min(SCAN_CHUNK_ROWS), w))
            .shuffle()
            .deflate(1)
            .create("scans")
    } else {
        builder.create("scans")
    }
}

/// HDF5's shuffle filter for 4-byte elements: byte `j` of element `i`
/// goes to `j * count + i`, bytes in the machine's order (the dataset's
/// type is the native float).
fn shuffle4(values: &[f32]) -> Vec<u8> {
    let count = values.len();
    let mut out = vec![0u8; count * 4];
    for (i, v) in values.iter().enumerate() {
        for (j, b) in v.to_ne_bytes().into_iter().enumerate() {
            out[j * count + i] = b;
        }
    }
    out
}

/// Writes `rows` (whole scans, starting at scan `first`, a multiple of the
/// chunk height) as finished chunks: each is shuffled and deflated exactly
/// as HDF5's own filters would (so every reader decodes it the usual
/// way), in parallel, then stored with `H5Dwrite_chunk` in order. HDF5
/// compresses on one thread under its global lock; this is what lets a
/// 2-core machine write simulations at twice the speed.
fn write_scan_rows(
    dataset: &hdf5::Dataset,
    first: usize,
    rows: &[f32],
    n: usize,
    w: usize,
) -> hdf5::Result<()> {
    use rayon::prelude::*;
    use std::io::Write;
    if n == 0 || w == 0 || rows.is_empty() {
        return Ok(());
    }
    let chunk_rows = n.min(SCAN_CHUNK_ROWS);
    debug_assert!(first % chunk_rows == 0 && rows.len() % w == 0);
    let compressed: Vec<std::io::Result<Vec<u8>>> = rows
        .par_chunks(chunk_rows * w)
        .map(|part| {
            // A partial last chunk is stored full size; HDF5 ignores what
            // lies beyond the dataset's extent.
            let mut full = part.to_vec();
            full.resize(chunk_rows * w, 0.0);
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::new(1));
            z.write_all(&shuffle4(&full))?;
            z.finish()
        })
        .collect();
    for (k, bytes) in compressed.into_iter().enumerate() {
        let bytes = bytes.map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
        let offset: [hdf5_sys::h5::hsize_t; 2] = [(first + k * chunk_rows) as u64, 0];
        let status = hdf5::sync::sync(|| unsafe {
            // SAFETY: a live dataset id, a 2-element offset for a rank-2
            // dataset, and `bytes` valid for its length during the call.
            hdf5_sys::h5d::H5Dwrite_chunk(
                dataset.id(),
                hdf5_sys::h5p::H5P_DEFAULT,
                0,
                offset.as_ptr(),
                bytes.len(),
                bytes.as_ptr().cast(),
            )
        });
        if status < 0 {
            return Err(hdf5::Error::from(
                format!("writing the scans chunk at row {}", offset[0]).as_str(),
            ));
        }
    }
    Ok(())
}

/// One block of consecutive scans and their annotations, for
/// [`write_dataset_streamed`].
#[derive(Debug, Clone, Default)]
pub struct DatasetBlock {
    /// `(k, W)` ranges, row-major.
    pub scans: Vec<f32>,
    pub timestamps: Vec<f64>,
    /// `(m, 6)` annotation rows of these scans, in scan order.
    pub circles: Vec<f32>,
    /// Rows of `circles` per scan (`k` values).
    pub circle_num: Vec<u32>,
    pub split: Vec<u8>,
}

/// [`write_dataset`] from blocks produced one after another (a simulation
/// drawn while earlier scans are compressed and written), never holding
/// more than a block and a chunk of ranges. The blocks must hold exactly
/// `num_scans` scans of `num_beams` beams; otherwise nothing is written.
pub fn write_dataset_streamed(
    path: &Path,
    num_scans: usize,
    num_beams: usize,
    settings: Option<&str>,
    blocks: impl IntoIterator<Item = DatasetBlock>,
) -> std::io::Result<()> {
    // The caller names the file (once).
    let hdf5_error = |e: hdf5::Error| std::io::Error::other(format!("HDF5: {e}"));
    let (n, w) = (num_scans, num_beams);
    super::write_atomically_with(path, |tmp| -> std::io::Result<()> {
        let file = hdf5::File::create(tmp).map_err(hdf5_error)?;
        let mut rest = DatasetArrays {
            scans: Vec::new(),
            num_beams: w,
            timestamps: Vec::with_capacity(n),
            circles: Vec::new(),
            circle_idx: Vec::with_capacity(n),
            circle_num: Vec::with_capacity(n),
            split: Some(Vec::with_capacity(n)),
        };
        let write = || -> std::io::Result<()> {
            let scans = create_scans(&file, n, w).map_err(hdf5_error)?;
            let chunk = n.clamp(1, SCAN_CHUNK_ROWS) * w.max(1);
            let (mut pending, mut written) = (Vec::<f32>::new(), 0usize);
            for block in blocks {
                let k = block.circle_num.len();
                let rows: usize = block.circle_num.iter().map(|&c| c as usize).sum();
                if block.scans.len() != k * w
                    || block.timestamps.len() != k
                    || block.split.len() != k
                    || block.circles.len() != 6 * rows
                    || written + pending.len() / w.max(1) + k > n
                {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        format!("an inconsistent block of {k} scans"),
                    ));
                }
                let mut offset = rest.circles.len() / 6;
                for &c in &block.circle_num {
                    rest.circle_idx.push(offset as u32);
                    offset += c as usize;
                }
                rest.circles.extend_from_slice(&block.circles);
                rest.circle_num.extend_from_slice(&block.circle_num);
                rest.timestamps.extend_from_slice(&block.timestamps);
                if let Some(s) = rest.split.as_mut() {
                    s.extend_from_slice(&block.split);
                }
                pending.extend_from_slice(&block.scans);
                let whole = pending.len() / chunk * chunk;
                if whole > 0 {
                    write_scan_rows(&scans, written, &pending[..whole], n, w)
                        .map_err(hdf5_error)?;
                    written += whole / w;
                    pending.drain(..whole);
                }
            }
            write_scan_rows(&scans, written, &pending, n, w).map_err(hdf5_error)?;
            written += pending.len() / w.max(1);
            if written != n && w > 0 {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("{written} scans given for {n}"),
                ));
            }
            write_annotations(&file, &rest, settings).map_err(hdf5_error)
        };
        let written = write();
        let closed = file.close().map_err(hdf5_error);
        written.and(closed)
    })
}

/// Writes a FROG-format dataset (SPEC section 2) atomically (errors do
/// not name `path`: the caller does, once): `scans`
/// chunked by scan rows with shuffle + gzip as FROG's files are, `circles`
/// gzip-compressed, the per-scan arrays plain, and `settings` (a JSON
/// record of how the data were made) as the root attribute `settings`.
pub fn write_dataset(
    path: &Path,
    arrays: &DatasetArrays,
    settings: Option<&str>,
) -> std::io::Result<()> {
    // The caller names the file (once).
    let hdf5_error = |e: hdf5::Error| std::io::Error::other(format!("HDF5: {e}"));
    super::write_atomically_with(path, |tmp| -> std::io::Result<()> {
        let file = hdf5::File::create(tmp).map_err(hdf5_error)?;
        let n = arrays.circle_idx.len();
        let w = arrays.num_beams;
        let write = || -> hdf5::Result<()> {
            if arrays.scans.len() != n * w {
                return Err(hdf5::Error::from(
                    format!("{} ranges for {n} scans of {w} beams", arrays.scans.len()).as_str(),
                ));
            }
            let scans = create_scans(&file, n, w)?;
            write_scan_rows(&scans, 0, &arrays.scans, n, w)?;
            write_annotations(&file, arrays, settings)
        };
        let written = write();
        let closed = file.close();
        written.and(closed).map_err(hdf5_error)
    })
}

/// Everything but `scans`: `circles` (gzip), the per-scan arrays and the
/// `settings` attribute.
fn write_annotations(
    file: &hdf5::File,
    arrays: &DatasetArrays,
    settings: Option<&str>,
) -> hdf5::Result<()> {
    let m = arrays.circles.len() / 6;
    let circles = ndarray::ArrayView2::from_shape((m, 6), &arrays.circles)
        .map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
    let builder = file.new_dataset_builder();
    let builder = if m > 0 {
        builder.chunk((m.clamp(1, 4096), 6)).deflate(4)
    } else {
        builder
    };
    builder.with_data(&circles).create("circles")?;
    file.new_dataset_builder()
        .with_data(&ndarray::ArrayView1::from(&arrays.circle_idx))
        .create("circle_idx")?;
    file.new_dataset_builder()
        .with_data(&ndarray::ArrayView1::from(&arrays.circle_num))
        .create("circle_num")?;
    file.new_dataset_builder()
        .with_data(&ndarray::ArrayView1::from(&arrays.timestamps))
        .create("timestamps")?;
    if let Some(split) = &arrays.split {
        file.new_dataset_builder()
            .with_data(&ndarray::ArrayView1::from(split))
            .create("split")?;
    }
    if let Some(text) = settings {
        let value: hdf5::types::VarLenUnicode = text
            .parse()
            .map_err(|e: hdf5::types::StringError| hdf5::Error::from(e.to_string().as_str()))?;
        file.new_attr::<hdf5::types::VarLenUnicode>()
            .create("settings")?
            .write_scalar(&value)?;
    }
    Ok(())
}

/// The sensor geometry a file of `num_beams`-beam scans records in its
/// `settings` (what `frog-eval sim` and `frog-ros bag2h5` write), if it
/// records one: see [`geometry_in_settings`].
pub fn recorded_geometry(
    path: &Path,
    num_beams: usize,
) -> Result<Option<frog_core::ScanGeometry>, ReadError> {
    match read_settings(path)? {
        Some(text) => geometry_in_settings(path, &text, num_beams),
        None => Ok(None),
    }
}

/// The sensor geometry in the `settings` text of the file at `path`.
/// `None` when the text records none: not a JSON object (free text is
/// someone else's note; text starting with `{` must parse), no
/// `geometry` member, or `geometry: null`
/// (`bag2h5` of a scanner it cannot describe). A `geometry` that is there
/// but wrong is an error naming the field: ignoring it would drop the
/// sensor check and the recorded range limits without a word, and read
/// the scans at the model's angles. So is a valid sensor of another width
/// than the file's `num_beams`-beam scans.
pub fn geometry_in_settings(
    path: &Path,
    text: &str,
    num_beams: usize,
) -> Result<Option<frog_core::ScanGeometry>, ReadError> {
    let invalid = |detail: String| ReadError::InvalidValue {
        path: path.into(),
        array: "settings (attribute)".into(),
        detail,
    };
    let v = match serde_json::from_str::<serde_json::Value>(text) {
        Ok(serde_json::Value::Object(v)) => v,
        // Meant as a JSON object but broken (Python's json.dumps writes
        // NaN, which JSON has not): not silently "no record".
        Err(e) if text.trim_start().starts_with('{') => {
            return Err(invalid(format!("not valid JSON: {e}")))
        }
        _ => return Ok(None),
    };
    let g = match v.get("geometry") {
        None | Some(serde_json::Value::Null) => return Ok(None),
        Some(serde_json::Value::Object(g)) => g,
        Some(other) => {
            return Err(invalid(format!(
                "geometry is {other}, expected an object with num_beams, angle_min, angle_increment, near, far, person_radius (or null)"
            )))
        }
    };
    let number = |k: &str| -> Result<f64, ReadError> {
        match g.get(k) {
            Some(value) => value
                .as_f64()
                .ok_or_else(|| invalid(format!("geometry.{k} is {value}, expected a number"))),
            None => Err(invalid(format!(
                "geometry.{k} is missing, expected a number"
            ))),
        }
    };
    let recorded = match g.get("num_beams") {
        Some(value) => value
            .as_u64()
            .and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| {
                invalid(format!(
                    "geometry.num_beams is {value}, expected a whole number of beams"
                ))
            })?,
        None => return Err(invalid("geometry.num_beams is missing".into())),
    };
    let geometry = frog_core::ScanGeometry::new(
        recorded,
        number("angle_min")?,
        number("angle_increment")?,
        number("near")?,
        number("far")?,
        number("person_radius")?,
    )
    .map_err(|e| invalid(format!("geometry: {e}")))?;
    if recorded != num_beams {
        return Err(ReadError::RecordedWidth {
            path: path.into(),
            recorded,
            scans: num_beams,
        });
    }
    Ok(Some(geometry))
}

/// The `settings` attribute of a dataset file (the JSON record `frog-eval
/// sim` writes), when it has one.
pub fn read_settings(path: &Path) -> Result<Option<String>, ReadError> {
    let file = h5::open(path)?;
    if !file
        .attr_names()
        .map(|n| n.iter().any(|a| a == "settings"))
        .unwrap_or(false)
    {
        return Ok(None);
    }
    let value: hdf5::types::VarLenUnicode = file
        .attr("settings")
        .and_then(|a| a.read_scalar())
        .map_err(|e| ReadError::Hdf5 {
            path: path.into(),
            array: "settings (attribute)".into(),
            detail: e.to_string(),
        })?;
    Ok(Some(value.as_str().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorded_geometry_is_read_or_refused_naming_the_field() {
        let path = Path::new("d.h5");
        let g = frog_core::ScanGeometry::frog();
        let record = |near: serde_json::Value| {
            serde_json::json!({"geometry": {
                "num_beams": 720, "angle_min": g.angle_min(), "angle_increment": g.angle_increment(),
                "near": near, "far": 10.0, "person_radius": 0.4,
            }})
            .to_string()
        };
        assert_eq!(
            geometry_in_settings(path, &record(serde_json::json!(0.2)), 720).unwrap(),
            Some(g)
        );
        // No record: free text, another JSON value, no or a null geometry.
        for text in [
            "made by hand",
            "[1, 2]",
            "{}",
            r#"{"geometry": null}"#,
            "{\"a\": 1}",
        ] {
            assert_eq!(
                geometry_in_settings(path, text, 720).unwrap(),
                None,
                "{text}"
            );
        }
        for (near, needle) in [
            (
                serde_json::json!("0.2"),
                "geometry.near is \"0.2\", expected a number",
            ),
            (serde_json::json!(null), "geometry.near is null"),
            (serde_json::json!(-1.0), "0 <= near < far"),
            (serde_json::json!(10.0), "0 <= near < far"),
            (serde_json::json!(1e30), "0 <= near < far"),
        ] {
            let err = geometry_in_settings(path, &record(near), 720)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("d.h5") && err.contains("settings") && err.contains(needle),
                "{err}"
            );
        }
        for (text, needle) in [
            (r#"{"geometry": 3}"#, "geometry is 3, expected an object"),
            (
                r#"{"geometry": {"num_beams": 720.5}}"#,
                "geometry.num_beams is 720.5",
            ),
            (
                r#"{"geometry": {"num_beams": "720"}}"#,
                "geometry.num_beams is \"720\"",
            ),
            (
                r#"{"geometry": {"num_beams": 720}}"#,
                "geometry.angle_min is missing",
            ),
            (r#"{"geometry": {}}"#, "geometry.num_beams is missing"),
        ] {
            let err = geometry_in_settings(path, text, 720)
                .unwrap_err()
                .to_string();
            assert!(err.contains(needle), "{err}");
        }
        // Python's json.dumps writes NaN, which is not JSON.
        let err = geometry_in_settings(path, r#"{"geometry": {"near": NaN}}"#, 720).unwrap_err();
        assert!(err.to_string().contains("not valid JSON"), "{err}");
        // A valid sensor, but for scans of another width.
        let err = geometry_in_settings(path, &record(serde_json::json!(0.2)), 360).unwrap_err();
        assert_eq!(
            err.to_string(),
            "d.h5: its settings record a sensor of 720 beams but its scans have 360"
        );
    }

    fn arrays(n: usize, w: usize, seed: u64) -> DatasetArrays {
        let mut rng = frog_core::sim::SimRng::new(seed);
        let scans: Vec<f32> = (0..n * w)
            .map(|i| match i % 97 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                _ => (rng.uniform() * 30.0) as f32,
            })
            .collect();
        let circle_num: Vec<u32> = (0..n).map(|_| rng.int(0, 3) as u32).collect();
        let mut circle_idx = Vec::new();
        let mut next = 0;
        for &c in &circle_num {
            circle_idx.push(next);
            next += c;
        }
        DatasetArrays {
            scans,
            num_beams: w,
            timestamps: (0..n).map(|i| 1.7e9 + i as f64 / 15.0).collect(),
            circles: (0..next as usize * 6)
                .map(|_| rng.uniform() as f32)
                .collect(),
            circle_idx,
            circle_num,
            split: Some((0..n).map(|i| (i % 5 == 0) as u8).collect()),
        }
    }

    fn same(a: &DatasetArrays, b: &DatasetArrays) {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.scans), bits(&b.scans));
        assert_eq!(a.num_beams, b.num_beams);
        assert_eq!(a.timestamps, b.timestamps);
        assert_eq!(bits(&a.circles), bits(&b.circles));
        assert_eq!(a.circle_idx, b.circle_idx);
        assert_eq!(a.circle_num, b.circle_num);
        assert_eq!(a.split, b.split);
    }

    /// Chunks compressed here and stored directly read back bit for bit
    /// through HDF5's own filters: full chunks, a partial last one, one
    /// scan, odd widths; and streaming in odd blocks writes the same data.
    #[test]
    fn directly_written_chunks_read_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        for (n, w, blocks) in [(700, 720, 3usize), (1, 450, 1), (256, 7, 5), (513, 360, 7)] {
            let a = arrays(n, w, n as u64);
            let path = dir.path().join(format!("d{n}.h5"));
            write_dataset(&path, &a, Some("{}")).unwrap();
            same(&a, &read_dataset_arrays(&path).unwrap());
            // Streamed in uneven blocks.
            let path = dir.path().join(format!("s{n}.h5"));
            let cuts: Vec<usize> = (0..=blocks).map(|k| k * n / blocks).collect();
            let parts = cuts.windows(2).map(|c| {
                let (lo, hi) = (c[0], c[1]);
                let (r0, r1) = (
                    a.circle_idx.get(lo).copied().unwrap_or(0) as usize,
                    if hi < n {
                        a.circle_idx[hi] as usize
                    } else {
                        a.circles.len() / 6
                    },
                );
                DatasetBlock {
                    scans: a.scans[lo * w..hi * w].to_vec(),
                    timestamps: a.timestamps[lo..hi].to_vec(),
                    circles: a.circles[r0 * 6..r1 * 6].to_vec(),
                    circle_num: a.circle_num[lo..hi].to_vec(),
                    split: a.split.as_ref().unwrap()[lo..hi].to_vec(),
                }
            });
            write_dataset_streamed(&path, n, w, None, parts).unwrap();
            same(&a, &read_dataset_arrays(&path).unwrap());
        }
    }

    #[test]
    fn streamed_blocks_must_add_up() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("short.h5");
        let a = arrays(10, 720, 1);
        let block = DatasetBlock {
            scans: a.scans[..5 * 720].to_vec(),
            timestamps: a.timestamps[..5].to_vec(),
            circles: a.circles[..a.circle_idx[5] as usize * 6].to_vec(),
            circle_num: a.circle_num[..5].to_vec(),
            split: vec![0; 5],
        };
        let err = write_dataset_streamed(&path, 10, 720, None, [block]).unwrap_err();
        assert!(err.to_string().contains("5 scans given for 10"), "{err}");
        assert!(!path.exists(), "nothing written");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "no temporary left"
        );
    }
}
