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
pub struct MetricsCsv {
    out: BufWriter<File>,
    path: PathBuf,
    fmt: ryu::Buffer,
    /// The row being formatted: it goes to the buffered writer in one `write_all`, so the
    /// buffer only ever holds whole rows and what reaches the disk (also before a SIGKILL)
    /// ends at a row boundary.
    line: Vec<u8>,
}

impl MetricsCsv {
    pub fn create(path: &Path, names: &[String]) -> std::io::Result<MetricsCsv> {
        let mut out = BufWriter::new(File::create(path)?);
        write!(out, "time_s")?;
        for n in names {
            write!(out, ",{n}")?;
        }
        writeln!(out)?;
        Ok(MetricsCsv {
            out,
            path: path.to_owned(),
            fmt: ryu::Buffer::new(),
            line: Vec::new(),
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
        self.out.write_all(&self.line)
    }

    pub fn finish(mut self) -> std::io::Result<PathBuf> {
        self.out.flush()?;
        Ok(self.path)
    }
}
