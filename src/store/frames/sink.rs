//! The writer thread: a [`FrameStore`] (an H5MD file or a job's frame segment) on a thread of
//! its own, fed by a bounded channel.

use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread;

use super::{Frame, H5mdError, Table};

/// Frames (or tables) the channel of a [`FrameSink`] holds before `send` blocks.
pub(super) const SINK_CAPACITY: usize = 4;

/// What a [`FrameSink`]'s thread writes into: an H5MD file ([`H5mdWriter`]) or a job's
/// frame segment ([`crate::store::frames::segment::SegmentWriter`]).
///
/// [`H5mdWriter`]: super::h5md::H5mdWriter
pub trait FrameStore {
    /// Append one frame.
    ///
    /// # Errors
    ///
    /// The store's own, see [`H5mdWriter::write_frame`].
    ///
    /// [`H5mdWriter::write_frame`]: super::h5md::H5mdWriter::write_frame
    fn write_frame(&mut self, frame: &Frame) -> Result<(), H5mdError>;
    /// Write a table.
    ///
    /// # Errors
    ///
    /// The store's own, see [`H5mdWriter::write_table`].
    ///
    /// [`H5mdWriter::write_table`]: super::h5md::H5mdWriter::write_table
    fn write_table(&mut self, table: &Table) -> Result<(), H5mdError>;
    /// Finish and close the file.
    ///
    /// # Errors
    ///
    /// The store's own, see [`H5mdWriter::finish`].
    ///
    /// [`H5mdWriter::finish`]: super::h5md::H5mdWriter::finish
    fn finish(self) -> Result<(), H5mdError>;
}

/// A message for the writer thread.
enum Msg {
    Frame(Frame),
    Table(Table),
}

/// A writer ([`FrameStore`]) running on its own thread, fed by a bounded channel (HDF5
/// serialises every call behind one lock, so exactly one thread touches the file).
///
/// Dropping a sink without [`finish`](Self::finish) still closes the channel and waits for
/// the thread, so the file is complete, but the thread's result is lost.
pub struct FrameSink {
    path: PathBuf,
    tx: Option<mpsc::SyncSender<Msg>>,
    thread: Option<thread::JoinHandle<Result<(), H5mdError>>>,
    /// The thread's error, once it has failed.
    failure: Arc<Mutex<Option<H5mdError>>>,
}

impl std::fmt::Debug for FrameSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameSink")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl FrameSink {
    /// Start a writer thread that writes into what `create` makes on it (at `path`, which
    /// errors name); creation errors are returned here.
    ///
    /// # Errors
    ///
    /// Those of `create`, and [`H5mdError::Thread`] if the thread cannot be started or dies
    /// before it replies.
    pub fn spawn_with<W: FrameStore>(
        path: PathBuf,
        create: impl FnOnce() -> Result<W, H5mdError> + Send + 'static,
    ) -> Result<Self, H5mdError> {
        let (tx, rx) = mpsc::sync_channel::<Msg>(SINK_CAPACITY);
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), H5mdError>>();
        let failure = Arc::new(Mutex::new(None));
        let thread_failure = Arc::clone(&failure);
        let thread = thread::Builder::new()
            .name("h5md-writer".to_owned())
            .spawn(move || {
                let writer = match create() {
                    Ok(w) => w,
                    Err(e) => {
                        // spawn() is waiting for this reply; if it is gone, nobody listens.
                        let _ = ready_tx.send(Err(e));
                        return Ok(());
                    }
                };
                let _ = ready_tx.send(Ok(()));
                drop(ready_tx);
                run_sink(writer, &rx, &thread_failure)
            })
            .map_err(|e| H5mdError::Thread {
                path: path.clone(),
                message: e.to_string(),
            })?;

        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                path,
                tx: Some(tx),
                thread: Some(thread),
                failure,
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let message = panic_message(thread.join().err());
                Err(H5mdError::Thread { path, message })
            }
        }
    }

    /// Send a frame; returns the writer's error if the thread has already failed.
    ///
    /// Blocks while the channel is full. A frame sent shortly before the thread fails may be
    /// accepted and then dropped; [`finish`](Self::finish) reports the failure in any case.
    ///
    /// # Errors
    ///
    /// A copy of the error the writer thread stopped with (see
    /// [`H5mdWriter::write_frame`]), or [`H5mdError::Thread`] if it died without one.
    ///
    /// [`H5mdWriter::write_frame`]: super::h5md::H5mdWriter::write_frame
    pub fn send(&self, frame: Frame) -> Result<(), H5mdError> {
        self.send_msg(Msg::Frame(frame))
    }

    /// Send a table (written under /observables); returns the writer's error if the thread
    /// has already failed.
    ///
    /// # Errors
    ///
    /// As [`send`](Self::send); the table's own errors are those of
    /// [`H5mdWriter::write_table`].
    ///
    /// [`H5mdWriter::write_table`]: super::h5md::H5mdWriter::write_table
    pub fn send_table(&self, table: Table) -> Result<(), H5mdError> {
        self.send_msg(Msg::Table(table))
    }

    fn send_msg(&self, msg: Msg) -> Result<(), H5mdError> {
        if let Some(e) = self.stored_failure() {
            return Err(e);
        }
        let sent = self.tx.as_ref().map(|tx| tx.send(msg));
        match sent {
            Some(Ok(())) => Ok(()),
            // The receiver is gone: the thread stopped, after storing its error if it had one.
            _ => Err(self.stored_failure().unwrap_or_else(|| H5mdError::Thread {
                path: self.path.clone(),
                message: "the writer thread stopped".to_owned(),
            })),
        }
    }

    fn stored_failure(&self) -> Option<H5mdError> {
        let slot = self
            .failure
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        slot.as_ref().map(H5mdError::duplicate)
    }

    /// Close the channel, join the thread, return its result.
    ///
    /// # Errors
    ///
    /// The error the writer thread stopped with (the first one: after it the thread takes no
    /// more messages), or that of closing the file; [`H5mdError::Thread`] if the thread
    /// panicked.
    pub fn finish(mut self) -> Result<(), H5mdError> {
        self.shut_down()
    }

    fn shut_down(&mut self) -> Result<(), H5mdError> {
        drop(self.tx.take());
        match self.thread.take() {
            None => Ok(()),
            Some(thread) => match thread.join() {
                Ok(result) => result,
                Err(payload) => Err(H5mdError::Thread {
                    path: self.path.clone(),
                    message: panic_message(Some(payload)),
                }),
            },
        }
    }
}

impl Drop for FrameSink {
    fn drop(&mut self) {
        let _ = self.shut_down();
    }
}

/// The writer thread's loop: write every message, then finish the file.
fn run_sink<W: FrameStore>(
    mut writer: W,
    rx: &mpsc::Receiver<Msg>,
    failure: &Mutex<Option<H5mdError>>,
) -> Result<(), H5mdError> {
    let mut result = Ok(());
    for msg in rx {
        result = match msg {
            Msg::Frame(frame) => writer.write_frame(&frame),
            Msg::Table(table) => writer.write_table(&table),
        };
        if result.is_err() {
            break;
        }
    }
    match result {
        Ok(()) => writer.finish(),
        Err(e) => {
            // Store the error before the receiver goes (when this function returns), so a
            // sender that finds the channel closed also finds the error.
            let mut slot = failure
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            *slot = Some(e.duplicate());
            drop(slot);
            // Close the file; its own result adds nothing to the first error.
            drop(writer);
            Err(e)
        }
    }
}

fn panic_message(payload: Option<Box<dyn std::any::Any + Send>>) -> String {
    match payload {
        None => "the writer thread stopped before replying".to_owned(),
        Some(p) => {
            let text = p
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "non-text panic payload".to_owned());
            format!("the writer thread panicked: {text}")
        }
    }
}
