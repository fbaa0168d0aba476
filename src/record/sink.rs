//! Where a run's ticks go: `metrics.csv` and the `.rrd`, behind one small trait.

use std::path::{Path, PathBuf};

use super::MetricsCsv;
use super::rrd::RrdWriter;
use crate::world::World;

/// A recorder of ticks. `record` gets the tick's signal row (named by the names the sink was
/// created with) and the world after the step; an error ends the run as failed.
pub trait Sink {
    /// The signal names, in row order, before the first tick (for sinks made before them).
    fn start(&mut self, _names: &[String]) {}
    fn record(&mut self, tick: u64, world: &World, row: &[f64]) -> Result<(), String>;
    /// Flushes and closes the output (also after a failure or an interruption).
    fn finish(self: Box<Self>) -> Result<(), String>;
}

/// `metrics.csv`, one row per tick.
pub struct CsvSink {
    csv: Option<MetricsCsv>,
    path: PathBuf,
}

impl CsvSink {
    pub fn create(path: &Path, names: &[String]) -> std::io::Result<CsvSink> {
        Ok(CsvSink {
            csv: Some(MetricsCsv::create(path, names)?),
            path: path.to_owned(),
        })
    }
}

impl Sink for CsvSink {
    fn record(&mut self, _tick: u64, world: &World, row: &[f64]) -> Result<(), String> {
        let Some(c) = self.csv.as_mut() else {
            return Ok(());
        };
        c.row(world.time_s(), row).map_err(|e| {
            // A write error (a full disk): the file is given up, not closed again.
            self.csv = None;
            format!("writing {}: {e}", self.path.display())
        })
    }

    fn finish(self: Box<Self>) -> Result<(), String> {
        match self.csv {
            Some(c) => c
                .finish()
                .map(|_| ())
                .map_err(|e| format!("writing {}: {e}", self.path.display())),
            None => Ok(()),
        }
    }
}

/// The `.rrd`: scalars every tick, 3D frames every `every_3d` ticks, written once per
/// `flush_every` ticks.
pub struct RrdSink {
    pub writer: RrdWriter,
    pub every_3d: u64,
    pub flush_every: u64,
}

impl Sink for RrdSink {
    fn record(&mut self, _tick: u64, world: &World, row: &[f64]) -> Result<(), String> {
        self.writer.push_scalars(world.tick, row);
        if world.tick.is_multiple_of(self.every_3d) {
            self.writer.push_frame(world.tick, world);
        }
        if world.tick.is_multiple_of(self.flush_every) {
            self.writer.flush().map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), String> {
        self.writer.finish().map_err(|e| e.to_string())
    }
}

/// The signals of a run in memory, column by column (`time_s` first, then the rows' names):
/// what `metrics.csv` would hold, without a file.
#[derive(Clone, Debug, Default)]
pub struct MetricsTable {
    pub names: Vec<String>,
    pub columns: Vec<Vec<f64>>,
}

/// Fills a shared [`MetricsTable`].
pub struct MemorySink(pub std::sync::Arc<std::sync::Mutex<MetricsTable>>);

impl Sink for MemorySink {
    fn start(&mut self, names: &[String]) {
        let mut t = self.0.lock().unwrap_or_else(|e| e.into_inner());
        t.names = std::iter::once("time_s".to_owned())
            .chain(names.iter().cloned())
            .collect();
        t.columns = vec![vec![]; t.names.len()];
    }

    fn record(&mut self, _tick: u64, world: &World, row: &[f64]) -> Result<(), String> {
        let mut t = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let values = std::iter::once(world.time_s()).chain(row.iter().copied());
        for (col, v) in t.columns.iter_mut().zip(values) {
            col.push(v);
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), String> {
        Ok(())
    }
}
