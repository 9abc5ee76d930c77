//! Many scans' worth of items (ground truths, detections) in one flat array,
//! addressed per scan by the dataset's `idx`/`num` layout.

use thiserror::Error;

/// A position in the robot frame (metres, X forward, Y left).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    pub x: f32,
    pub y: f32,
}

/// One scored detection: a person hypothesis at `(x, y)` with confidence `score`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Detection {
    pub score: f32,
    pub x: f32,
    pub y: f32,
}

impl Detection {
    /// The detection's position.
    pub fn point(&self) -> Point {
        Point {
            x: self.x,
            y: self.y,
        }
    }
}

/// Largest row index or count of an `idx`/`num` layout: the dataset format
/// stores them as uint32, and every front end accepts the same range.
pub const MAX_INDEX: u64 = u32::MAX as u64;

/// A row of values that is not a valid ground truth or detection.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RowError {
    #[error("row {row} is ({x}, {y}): coordinates must be finite metres")]
    NonFiniteCentre { row: usize, x: f32, y: f32 },
    #[error("row {row} is ({score}, {x}, {y}): score, x and y must be finite")]
    NonFiniteDetection {
        row: usize,
        score: f32,
        x: f32,
        y: f32,
    },
}

/// Ground-truth centres from row-major rows of `columns >= 2` values
/// (columns 0 and 1 are x and y; a dataset's six `circles` columns work as
/// they are): every centre finite. The one rule for files and Python.
pub fn points_from_rows(values: &[f32], columns: usize) -> Result<Vec<Point>, RowError> {
    let columns = columns.max(2);
    values
        .chunks_exact(columns)
        .enumerate()
        .map(|(row, r)| {
            let (x, y) = (r[0], r[1]);
            if x.is_finite() && y.is_finite() {
                Ok(Point { x, y })
            } else {
                Err(RowError::NonFiniteCentre { row, x, y })
            }
        })
        .collect()
}

/// Detections from row-major rows `score, x, y`: every value finite.
pub fn detections_from_rows(values: &[f32]) -> Result<Vec<Detection>, RowError> {
    values
        .chunks_exact(3)
        .enumerate()
        .map(|(row, r)| {
            let (score, x, y) = (r[0], r[1], r[2]);
            if score.is_finite() && x.is_finite() && y.is_finite() {
                Ok(Detection { score, x, y })
            } else {
                Err(RowError::NonFiniteDetection { row, score, x, y })
            }
        })
        .collect()
}

/// Why an `idx`/`num` layout does not describe a valid set of scans.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LayoutError {
    #[error("idx has {idx} entries but num has {num}: they must have one entry per scan")]
    LengthMismatch { idx: usize, num: usize },
    #[error(
        "scans {first} and {second} share rows (from row {row}): each row may belong to one scan"
    )]
    Overlapping {
        first: usize,
        second: usize,
        row: u64,
    },
    #[error("scan {scan}: idx {idx} + num {num} = {end} exceeds the {len} available rows")]
    OutOfBounds {
        scan: usize,
        idx: u64,
        num: u64,
        end: u64,
        len: usize,
    },
}

/// Items of many scans in one flat array; scan `i` owns
/// `items[start[i] .. start[i] + count[i]]`.
///
/// Ranges may leave gaps but not overlap (each row belongs to at most one
/// scan, so no file can make them address N x M items); every range is
/// checked to lie inside `items` at construction, so [`PerScan::scan`]
/// never panics.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PerScan<T> {
    items: Vec<T>,
    start: Vec<usize>,
    count: Vec<usize>,
}

impl<T> PerScan<T> {
    /// Builds from the dataset layout: `idx[i]` is the first row of scan `i`,
    /// `num[i]` its number of rows.
    pub fn from_idx_num(items: Vec<T>, idx: &[u64], num: &[u64]) -> Result<Self, LayoutError> {
        if idx.len() != num.len() {
            return Err(LayoutError::LengthMismatch {
                idx: idx.len(),
                num: num.len(),
            });
        }
        let len = items.len();
        let mut start = Vec::with_capacity(idx.len());
        let mut count = Vec::with_capacity(idx.len());
        for (scan, (&i, &n)) in idx.iter().zip(num).enumerate() {
            let end = i.saturating_add(n);
            if end > len as u64 {
                return Err(LayoutError::OutOfBounds {
                    scan,
                    idx: i,
                    num: n,
                    end,
                    len,
                });
            }
            start.push(i as usize);
            count.push(n as usize);
        }
        // Disjoint ranges (gaps allowed): an overlap double-counts rows, and
        // would let a tiny file address N x M items. Files list scans in
        // row order, so one pass usually does; otherwise sort by start.
        let mut ranges: Vec<usize> = (0..idx.len()).filter(|&s| num[s] > 0).collect();
        if !ranges.windows(2).all(|w| idx[w[0]] <= idx[w[1]]) {
            ranges.sort_by_key(|&s| (idx[s], s));
        }
        for w in ranges.windows(2) {
            let (a, b) = (w[0], w[1]);
            if idx[b] < idx[a] + num[a] {
                let (first, second) = (a.min(b), a.max(b));
                return Err(LayoutError::Overlapping {
                    first,
                    second,
                    row: idx[b],
                });
            }
        }
        Ok(Self {
            items,
            start,
            count,
        })
    }

    /// Builds a contiguous layout from per-scan item lists.
    pub fn from_scans<I: IntoIterator<Item = Vec<T>>>(scans: I) -> Self {
        let mut out = Self {
            items: Vec::new(),
            start: Vec::new(),
            count: Vec::new(),
        };
        for scan in scans {
            out.push_scan(scan);
        }
        out
    }

    /// Appends scans laid out back to back: `counts[i]` items each, taken in
    /// order from `items` (whose length must be the sum of `counts`).
    pub fn extend_contiguous(
        &mut self,
        items: Vec<T>,
        counts: &[usize],
    ) -> Result<(), LayoutError> {
        let total: usize = counts.iter().sum();
        if total != items.len() {
            return Err(LayoutError::OutOfBounds {
                scan: self.num_scans() + counts.len().saturating_sub(1),
                idx: self.items.len() as u64,
                num: total as u64,
                end: (self.items.len() + total) as u64,
                len: self.items.len() + items.len(),
            });
        }
        let mut first = self.items.len();
        self.items.extend(items);
        self.start.reserve(counts.len());
        self.count.reserve(counts.len());
        for &n in counts {
            self.start.push(first);
            self.count.push(n);
            first += n;
        }
        Ok(())
    }

    /// Appends one scan at the end.
    pub fn push_scan<I: IntoIterator<Item = T>>(&mut self, scan: I) {
        let first = self.items.len();
        self.items.extend(scan);
        self.start.push(first);
        self.count.push(self.items.len() - first);
    }

    /// Number of scans.
    pub fn num_scans(&self) -> usize {
        self.start.len()
    }

    /// Total number of items addressed by the scans (overlapping rows count once per scan).
    pub fn num_items(&self) -> usize {
        self.count.iter().sum()
    }

    /// The items of scan `i`. Panics only if `i >= num_scans()`.
    pub fn scan(&self, i: usize) -> &[T] {
        &self.items[self.start[i]..self.start[i] + self.count[i]]
    }

    /// Iterates over the scans in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &[T]> + '_ {
        (0..self.num_scans()).map(move |i| self.scan(i))
    }

    /// The per-scan item counts.
    pub fn counts(&self) -> &[usize] {
        &self.count
    }

    /// Where each scan's items start in the flat array (`idx` of the
    /// dataset layout).
    pub fn starts(&self) -> &[usize] {
        &self.start
    }

    /// Keeps only the scans for which `keep(scan_index)` is true, in order.
    pub fn select_scans(&self, mut keep: impl FnMut(usize) -> bool) -> Self
    where
        T: Clone,
    {
        Self::from_scans(
            (0..self.num_scans())
                .filter(|&i| keep(i))
                .map(|i| self.scan(i).to_vec()),
        )
    }

    /// Keeps only the items for which `keep` is true; scans keep their order.
    pub fn filter_items(&self, mut keep: impl FnMut(&T) -> bool) -> Self
    where
        T: Clone,
    {
        let mut out = Self {
            items: Vec::with_capacity(self.num_items()),
            start: Vec::new(),
            count: Vec::new(),
        };
        for scan in self.iter() {
            out.push_scan(scan.iter().filter(|t| keep(t)).cloned());
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_layouts_are_bounded() {
        // Three scans each claiming both rows: six items from two.
        let err = PerScan::from_idx_num(vec![1, 2], &[0, 0, 0], &[2, 2, 2]).unwrap_err();
        assert_eq!(
            err,
            LayoutError::Overlapping {
                first: 0,
                second: 1,
                row: 0
            }
        );
        // A partial overlap within the row count, out of order too.
        let err = PerScan::from_idx_num(vec![1, 2, 3, 4], &[2, 0], &[2, 3]).unwrap_err();
        assert_eq!(
            err,
            LayoutError::Overlapping {
                first: 0,
                second: 1,
                row: 2
            }
        );
        // Gaps, empty scans anywhere and scans listed out of row order are fine.
        let ok = PerScan::from_idx_num(vec![1, 2, 3, 4], &[3, 0, 0, 1], &[1, 1, 0, 1]).unwrap();
        assert_eq!(
            (ok.scan(0), ok.scan(1), ok.scan(3)),
            (&[4][..], &[1][..], &[2][..])
        );
        let mut joined = PerScan::default();
        joined.extend_contiguous(vec![1, 2, 3], &[2, 0, 1]).unwrap();
        assert_eq!(
            (joined.scan(0), joined.scan(1), joined.scan(2)),
            (&[1, 2][..], &[][..], &[3][..])
        );
        assert!(joined.extend_contiguous(vec![1], &[2]).is_err());
    }

    #[test]
    fn row_rules() {
        assert_eq!(
            points_from_rows(&[1.0, 2.0, 9.0, 3.0, 4.0, 9.0], 3)
                .unwrap()
                .len(),
            2
        );
        assert!(matches!(
            points_from_rows(&[1.0, f32::NAN], 2),
            Err(RowError::NonFiniteCentre { row: 0, .. })
        ));
        assert!(matches!(
            detections_from_rows(&[0.5, 1.0, 0.0, f32::INFINITY, 0.0, 0.0]),
            Err(RowError::NonFiniteDetection { row: 1, .. })
        ));
    }
}
