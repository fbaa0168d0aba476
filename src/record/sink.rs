//! Where a run's ticks go: `metrics.csv` and the `.rrd`, behind one small trait; and
//! [`Background`], which runs sinks on their own thread behind a bounded channel, so that
//! formatting and writing cost the tick thread only a copy of the row.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use super::MetricsCsv;
use super::rrd::{Frame, RrdWriter};

/// One tick as the sinks get it: the world's tick and time after the step, the signal row
/// (named by the names the sink was created with), and a 3D frame when one is due.
#[derive(Clone, Debug)]
pub struct Sample {
    pub tick: u64,
    pub time_s: f64,
    pub row: Vec<f64>,
    pub frame: Option<Frame>,
}

/// A recorder of ticks; an error ends the run as failed.
pub trait Sink: Send {
    /// The signal names, in row order, before the first tick (for sinks made before them).
    fn start(&mut self, _names: &[String]) {}
    /// The ticks at which it wants a 3D [`Frame`] (every this many; `None`: never).
    fn frame_every(&self) -> Option<u64> {
        None
    }
    fn record(&mut self, sample: &Sample) -> Result<(), String>;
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
    fn record(&mut self, s: &Sample) -> Result<(), String> {
        let Some(c) = self.csv.as_mut() else {
            return Ok(());
        };
        c.row(s.time_s, &s.row).map_err(|e| {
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

/// The `.rrd`: scalars every tick, 3D frames every `every_3d` ticks, written at tick
/// `first_flush` and then once per `flush_every` ticks.
///
/// Every flush makes one Rerun chunk per entity (each series and each link's pose), and each
/// chunk pays its Arrow schema, compression and manifest entry: fewer, longer chunks cost the
/// encoder less and make a smaller file (docs/performance.md). The first flush comes after 1 s
/// so that a run killed early still leaves a readable recording (`tests/run.rs`).
pub struct RrdSink {
    pub writer: RrdWriter,
    pub every_3d: u64,
    pub first_flush: u64,
    pub flush_every: u64,
}

impl Sink for RrdSink {
    fn frame_every(&self) -> Option<u64> {
        Some(self.every_3d)
    }

    fn record(&mut self, s: &Sample) -> Result<(), String> {
        self.writer.push_scalars(s.tick, &s.row);
        if let Some(f) = s
            .frame
            .as_ref()
            .filter(|_| s.tick.is_multiple_of(self.every_3d))
        {
            self.writer.push_frame(s.tick, f);
        }
        if s.tick == self.first_flush || s.tick.is_multiple_of(self.flush_every) {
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

    fn record(&mut self, s: &Sample) -> Result<(), String> {
        let mut t = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let values = std::iter::once(s.time_s).chain(s.row.iter().copied());
        for (col, v) in t.columns.iter_mut().zip(values) {
            col.push(v);
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), String> {
        Ok(())
    }
}

/// Sinks on their own thread: the tick thread hands over [`Sample`]s in batches of `BATCH`
/// through a channel of `capacity` batches (it waits when the writers fall that far behind;
/// batching keeps the thread hand-over off most ticks). The first error a sink returns is
/// reported at the next `record` and otherwise by `finish`, which sends what is left, closes
/// every sink (also after a failure or an interruption) and joins the thread.
pub struct Background {
    tx: Option<SyncSender<Vec<Sample>>>,
    batch: Vec<Sample>,
    /// Batches the writer thread has written come back here, and their samples wait in
    /// `spare` to be filled again: the tick thread copies each row into a row buffer that
    /// already exists instead of allocating one (which the writer thread then freed).
    returned: Receiver<Vec<Sample>>,
    spare: Vec<Sample>,
    thread: Option<JoinHandle<Result<(), String>>>,
    error: Arc<Mutex<Option<String>>>,
    failed: Arc<AtomicBool>,
    /// `record` has returned the error (so `finish` does not report it again).
    reported: bool,
    frame_every: Option<u64>,
}

/// Samples per hand-over to the writer thread.
const BATCH: usize = 32;

impl Background {
    pub fn start(sinks: Vec<Box<dyn Sink>>, capacity: usize) -> std::io::Result<Background> {
        let frame_every = sinks.iter().filter_map(|s| s.frame_every()).min();
        let (tx, rx) = sync_channel::<Vec<Sample>>(capacity.max(1));
        let (give_back, returned) = sync_channel::<Vec<Sample>>(capacity.max(1) + 1);
        let error = Arc::new(Mutex::new(None));
        let failed = Arc::new(AtomicBool::new(false));
        let (slot, flag) = (error.clone(), failed.clone());
        let thread = std::thread::Builder::new()
            .name("comanip-record".into())
            .spawn(move || write_all(sinks, rx, give_back, slot, flag))?;
        Ok(Background {
            tx: Some(tx),
            batch: Vec::with_capacity(BATCH),
            returned,
            spare: Vec::with_capacity(BATCH),
            thread: Some(thread),
            error,
            failed,
            reported: false,
            frame_every,
        })
    }

    fn error(&self) -> Option<String> {
        self.error.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Hands the batch over; `false` if the writer thread is gone. The next batch is one the
    /// writer gave back, if any, its samples kept for reuse.
    fn send(&mut self) -> bool {
        let next = match self.returned.try_recv() {
            Ok(mut written) => {
                if self.spare.len() < BATCH {
                    self.spare.append(&mut written);
                }
                written.clear();
                written
            }
            Err(_) => Vec::with_capacity(BATCH),
        };
        let batch = std::mem::replace(&mut self.batch, next);
        self.tx.as_ref().is_some_and(|tx| tx.send(batch).is_ok())
    }
}

/// The writer thread: every sample to every sink until the channel closes or a sink fails
/// (then the rest is drained unwritten); then every sink is closed.
fn write_all(
    mut sinks: Vec<Box<dyn Sink>>,
    rx: Receiver<Vec<Sample>>,
    give_back: SyncSender<Vec<Sample>>,
    slot: Arc<Mutex<Option<String>>>,
    failed: Arc<AtomicBool>,
) -> Result<(), String> {
    for batch in rx {
        if failed.load(Ordering::Relaxed) {
            continue;
        }
        'batch: for sample in &batch {
            for s in sinks.iter_mut() {
                if let Err(e) = s.record(sample) {
                    *slot.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                    failed.store(true, Ordering::Relaxed);
                    break 'batch;
                }
            }
        }
        // Written: back to the tick thread for reuse (dropped if it has enough).
        let _ = give_back.try_send(batch);
    }
    let mut first = None;
    for s in sinks {
        if let Err(e) = s.finish() {
            first.get_or_insert(e);
        }
    }
    first.map_or(Ok(()), Err)
}

impl Background {
    /// The ticks at which one of its sinks wants a 3D frame (every this many).
    pub fn frame_every(&self) -> Option<u64> {
        self.frame_every
    }

    /// Hands one tick's sample over (it is moved, not copied, to the writer thread).
    pub fn record(&mut self, sample: Sample) -> Result<(), String> {
        self.push(sample)
    }

    /// Hands one tick's row over, copied into a row buffer the writer thread gave back (no
    /// allocation in steady state).
    pub fn record_row(
        &mut self,
        tick: u64,
        time_s: f64,
        row: &[f64],
        frame: Option<Frame>,
    ) -> Result<(), String> {
        let mut sample = self.spare.pop().unwrap_or_else(|| Sample {
            tick,
            time_s,
            row: Vec::with_capacity(row.len()),
            frame: None,
        });
        sample.tick = tick;
        sample.time_s = time_s;
        sample.row.clear();
        sample.row.extend_from_slice(row);
        sample.frame = frame;
        self.push(sample)
    }

    /// Into the batch, handed over when full; the writer thread's error once it has failed.
    fn push(&mut self, sample: Sample) -> Result<(), String> {
        if self.failed.load(Ordering::Relaxed) {
            self.reported = true;
            return Err(self.error().unwrap_or_default());
        }
        self.batch.push(sample);
        if self.batch.len() >= BATCH && !self.send() {
            self.reported = true;
            return Err(self
                .error()
                .unwrap_or_else(|| "the recording thread ended".into()));
        }
        Ok(())
    }

    /// Sends what is left, closes every sink and joins the thread.
    pub fn finish(mut self) -> Result<(), String> {
        if !self.batch.is_empty() {
            self.send();
        }
        drop(self.tx.take());
        let joined = self.thread.take().map(|t| t.join());
        let closed = match joined {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err("the recording thread panicked".into()),
            None => Ok(()),
        };
        // A sink's write error is reported once: by `record`, or here if it came after.
        match (self.error(), closed) {
            (Some(_), _) if self.reported => Ok(()),
            (Some(e), _) => Err(e),
            (None, r) => r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(n: u64) -> Vec<Sample> {
        (0..n)
            .map(|k| Sample {
                tick: k + 1,
                time_s: (k + 1) as f64 * 1e-3,
                row: vec![k as f64 * 0.1, (k as f64).sin(), 1.0 / (k + 1) as f64],
                frame: None,
            })
            .collect()
    }

    /// The writer thread writes what the tick thread would have: the same bytes, every row
    /// (a last partial batch included), in order.
    #[test]
    fn background_writes_the_same_bytes() {
        let dir = std::env::temp_dir().join(format!("comanip-bg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let (direct, threaded) = (dir.join("direct.csv"), dir.join("threaded.csv"));
        let mut d: Box<dyn Sink> = Box::new(CsvSink::create(&direct, &names).unwrap());
        let t: Box<dyn Sink> = Box::new(CsvSink::create(&threaded, &names).unwrap());
        let mut bg = Background::start(vec![t], 2).unwrap();
        for s in samples(1000 + BATCH as u64 / 2) {
            d.record(&s).unwrap();
            bg.record(s).unwrap();
        }
        d.finish().unwrap();
        bg.finish().unwrap();
        let (a, b) = (
            std::fs::read(&direct).unwrap(),
            std::fs::read(&threaded).unwrap(),
        );
        println!(
            "{} bytes, {} lines",
            a.len(),
            a.iter().filter(|&&c| c == b'\n').count()
        );
        assert!(a == b);
        let _ = std::fs::remove_dir_all(&dir);
    }

    struct Failing(u64);

    impl Sink for Failing {
        fn record(&mut self, s: &Sample) -> Result<(), String> {
            if s.tick >= self.0 {
                Err(format!("disk full at tick {}", s.tick))
            } else {
                Ok(())
            }
        }
        fn finish(self: Box<Self>) -> Result<(), String> {
            Ok(())
        }
    }

    /// A sink's error on the writer thread reaches the tick thread once: at a later `record`
    /// when there is one, otherwise at `finish`.
    #[test]
    fn background_reports_a_sink_error_once() {
        let mut bg = Background::start(vec![Box::new(Failing(10))], 1).unwrap();
        let mut errors = vec![];
        for s in samples(2000) {
            if let Err(e) = bg.record(s) {
                errors.push(e);
                break;
            }
        }
        assert_eq!(errors, vec!["disk full at tick 10".to_string()]);
        assert_eq!(bg.finish(), Ok(()), "reported already");
        let mut bg = Background::start(vec![Box::new(Failing(10))], 1).unwrap();
        for s in samples(20) {
            bg.record(s).unwrap(); // fewer than a batch: nothing reaches the sink yet
        }
        assert_eq!(bg.finish(), Err("disk full at tick 10".to_string()));
    }
}
