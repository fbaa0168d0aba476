//! Everything a run writes: the `.rrd` for the Rerun viewer ([`rrd`]), `metrics.csv` (one row
//! per tick, the same scalar series as `plots/…` in the `.rrd`) and `summary.json`.

pub mod blueprint;
pub mod names;
pub mod report;
pub mod rrd;
pub mod signals;
pub mod sink;

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

pub use signals::Row;

/// Refuses to write into a non-empty directory unless `force` (nothing the user had is
/// replaced silently); creates it otherwise. `hint` ends the refusal (how to force or move).
pub fn prepare_out_dir(dir: &Path, force: bool, hint: &str) -> anyhow::Result<()> {
    use anyhow::Context;
    if dir.exists() {
        let non_empty = std::fs::read_dir(dir)
            .with_context(|| format!("cannot read output directory {}", dir.display()))?
            .next()
            .is_some();
        if non_empty && !force {
            anyhow::bail!("output directory {} is not empty; {hint}", dir.display());
        }
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// Output files of a run.
pub struct Outputs {
    pub dir: PathBuf,
    pub rrd: Option<PathBuf>,
    /// Also stream the recording to a viewer while it is written (`--viewer`, `--connect`).
    pub live: Option<Live>,
    pub metrics: Option<PathBuf>,
    /// `summary.json` (`None`: the summary is only returned, e.g. to Python).
    pub summary: Option<PathBuf>,
}

/// A viewer the recording streams to, beside run.rrd.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Live {
    /// Spawn the Rerun viewer (`rerun` on PATH) and stream to it.
    Spawn,
    /// Stream to a viewer or gRPC server already listening, e.g.
    /// `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
}

impl Outputs {
    pub fn new(dir: &Path, rrd: bool, metrics: bool) -> Outputs {
        Outputs {
            dir: dir.to_owned(),
            rrd: rrd.then(|| dir.join("run.rrd")),
            live: None,
            metrics: metrics.then(|| dir.join("metrics.csv")),
            summary: Some(dir.join("summary.json")),
        }
    }

    /// No files at all: the summary is returned and the signals go to the sinks given to
    /// `run::run_with_sinks`.
    pub fn none() -> Outputs {
        Outputs {
            dir: PathBuf::new(),
            rrd: None,
            live: None,
            metrics: None,
            summary: None,
        }
    }
}

/// Streams `metrics.csv`: `time_s` then one column per signal, named like its `.rrd` entity.
/// Numbers are written in their shortest round-trip form (ryu: several times faster than
/// `Display`, which matters at one row per tick), so equal runs give equal bytes.
///
/// After a SIGKILL every row on disk is whole. Rows reach the buffered writer one whole row at
/// a time, so each `write` ends at a row boundary; but Linux stops a `write` that a fatal
/// signal interrupts between two pages (`generic_perform_write`), so a row must not straddle
/// a page either. Before a row that would, the row in front of it is lengthened to end on the
/// page boundary by trailing zeros in its fractional digits, which leave every value the same
/// number ([`pad_row`]). A row wider than a page (five robots on the paper's scene), and the
/// first row when the header leaves it straddling a page, cannot be kept whole that way; a
/// reader drops a cut last row (`report` does).
pub struct MetricsCsv {
    out: BufWriter<File>,
    path: PathBuf,
    fmt: ryu::Buffer,
    /// The row being formatted.
    line: Vec<u8>,
    /// The last whole row, held back until the next one shows whether it must be padded.
    held: Vec<u8>,
    /// Bytes handed to `out` so far: the file offset at which `held` will start.
    offset: u64,
}

/// The granularity at which the kernel can cut a write: a page. Larger pages (16 or 64 KiB)
/// are multiples of it, so rows kept within 4 KiB pages are kept within those too.
const PAGE: u64 = 4096;

impl MetricsCsv {
    pub fn create(path: &Path, names: &[String]) -> std::io::Result<MetricsCsv> {
        let mut header = b"time_s".to_vec();
        for n in names {
            header.push(b',');
            header.extend_from_slice(n.as_bytes());
        }
        header.push(b'\n');
        let mut out = BufWriter::new(File::create(path)?);
        out.write_all(&header)?;
        Ok(MetricsCsv {
            out,
            path: path.to_owned(),
            fmt: ryu::Buffer::new(),
            line: Vec::new(),
            held: Vec::new(),
            offset: header.len() as u64,
        })
    }

    pub fn row(&mut self, time_s: f64, values: &[f64]) -> std::io::Result<()> {
        self.line.clear();
        self.line
            .extend_from_slice(self.fmt.format(time_s).as_bytes());
        for v in values {
            self.line.push(b',');
            self.line.extend_from_slice(self.fmt.format(*v).as_bytes());
        }
        self.line.push(b'\n');
        if !self.held.is_empty() {
            let start = self.offset + self.held.len() as u64;
            let len = self.line.len() as u64;
            if len <= PAGE && start / PAGE != (start + len - 1) / PAGE {
                pad_row(&mut self.held, (PAGE - start % PAGE) as usize);
            }
            self.out.write_all(&self.held)?;
            self.offset += self.held.len() as u64;
        }
        std::mem::swap(&mut self.held, &mut self.line);
        Ok(())
    }

    pub fn finish(mut self) -> std::io::Result<PathBuf> {
        self.out.write_all(&self.held)?;
        self.out.flush()?;
        Ok(self.path)
    }
}

/// Lengthens a CSV row (ending in `\n`) by `extra` bytes without changing any value: zeros
/// appended to the fractional digits of its numbers (before an exponent), spread evenly over
/// the fields that have a decimal point. A row without one is left as it is.
fn pad_row(row: &mut Vec<u8>, extra: usize) {
    let body = &row[..row.len() - 1];
    // Where each padded field's zeros go: the end of its fraction.
    let mut spots = Vec::new();
    let mut field_start = 0;
    for end in body
        .iter()
        .enumerate()
        .filter(|&(_, &c)| c == b',')
        .map(|(i, _)| i)
        .chain([body.len()])
    {
        let field = &body[field_start..end];
        if field.contains(&b'.') {
            let e = field.iter().position(|&c| c == b'e' || c == b'E');
            spots.push(field_start + e.unwrap_or(field.len()));
        }
        field_start = end + 1;
    }
    if spots.is_empty() {
        return;
    }
    let (each, rest) = (extra / spots.len(), extra % spots.len());
    let mut padded = Vec::with_capacity(row.len() + extra);
    let mut from = 0;
    for (k, &at) in spots.iter().enumerate() {
        padded.extend_from_slice(&row[from..at]);
        padded.resize(padded.len() + each + usize::from(k < rest), b'0');
        from = at;
    }
    padded.extend_from_slice(&row[from..]);
    *row = padded;
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Rows of random widths and values (exponents, signs, NaN, ±inf, whole numbers) read back
    /// bit for bit, and no row of at most a page straddles a page boundary except the first,
    /// whose place the header fixes.
    #[test]
    fn padded_rows_keep_their_values_and_stay_within_a_page() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let dir = std::env::temp_dir().join(format!("comanip-csv-pad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.csv");
        let width = 90;
        let names: Vec<String> = (0..width).map(|k| format!("signal/{k}")).collect();
        let mut csv = MetricsCsv::create(&path, &names).unwrap();
        let mut written = Vec::new();
        for tick in 0..3000 {
            let row: Vec<f64> = (0..width)
                .map(|_| match rng.random_range(0..8) {
                    0 => f64::NAN,
                    1 => f64::INFINITY * if rng.random() { 1.0 } else { -1.0 },
                    2 => rng.random_range(-5i32..5) as f64,
                    3 => rng.random::<f64>() * 1e-9,
                    4 => rng.random::<f64>() * 1e22,
                    _ => rng.random::<f64>() - 0.5,
                })
                .collect();
            csv.row(tick as f64 * 1e-3, &row).unwrap();
            written.push(row);
        }
        csv.finish().unwrap();
        let text = std::fs::read(&path).unwrap();
        let mut start = 0;
        let (mut padded, mut straddling) = (0, 0);
        for (n, line) in text.split_inclusive(|&c| c == b'\n').enumerate() {
            let (first, last) = (start as u64 / PAGE, (start + line.len() - 1) as u64 / PAGE);
            if n >= 2 && line.len() as u64 <= PAGE && first != last {
                straddling += 1;
            }
            if n >= 1 {
                let fields: Vec<&str> = std::str::from_utf8(line)
                    .unwrap()
                    .trim_end()
                    .split(',')
                    .collect();
                let values = &written[n - 1];
                assert_eq!(fields.len(), width + 1);
                for (f, v) in fields[1..].iter().zip(values) {
                    let read: f64 = f.parse().unwrap();
                    assert!(read.to_bits() == v.to_bits() || (read.is_nan() && v.is_nan()));
                    padded += usize::from(f.ends_with("00") || f.contains("00e"));
                }
            }
            start += line.len();
        }
        println!("{padded} fields carry padding zeros; {straddling} rows straddle a page");
        assert_eq!(straddling, 0);
        assert!(padded > 100, "the rows were padded");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
