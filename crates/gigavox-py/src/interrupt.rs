//! Long work without the GIL, interruptible by Ctrl-C, panic-proof.
//!
//! [`run`] executes the work on a scoped worker thread while the calling (Python) thread waits with the
//! GIL released, waking every [`POLL`] to run Python's signal handlers (`check_signals`, which only the
//! main thread can do) and the caller's `tick` (a progress bar). A pending `KeyboardInterrupt` sets the
//! work's stop flag; the work notices it between passes (or between slabs), ends early, and the
//! interrupt is raised once the worker has returned, so nothing is left running behind Python's back.
//! A panic in the work becomes `gigavox.Error` instead of unwinding into Python.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use pyo3::prelude::*;

use crate::errors::Failure;

/// How often the waiting thread looks for signals.
const POLL: Duration = Duration::from_millis(50);

/// Runs `work` without the GIL; a Ctrl-C sets `stop`, which the work must notice. See the module docs.
pub fn run<R: Send>(
    py: Python<'_>,
    stop: &AtomicBool,
    work: impl FnOnce() -> R + Send,
    mut tick: impl FnMut(Python<'_>) -> PyResult<()>,
) -> PyResult<R> {
    let mut raised: Option<PyErr> = None;
    let outcome = std::thread::scope(|s| {
        let (done_tx, done_rx) = mpsc::channel::<()>();
        // `detach` needs a `Sync` closure; a `Receiver` is only `Send`.
        let done_rx = std::sync::Mutex::new(done_rx);
        let handle = s.spawn(move || {
            let result = catch_unwind(AssertUnwindSafe(work));
            let _ = done_tx.send(());
            result
        });
        loop {
            let finished = py.detach(|| match done_rx.lock().map(|rx| rx.recv_timeout(POLL)) {
                Err(_) => true,
                Ok(r) => match r {
                    Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => true,
                    Err(mpsc::RecvTimeoutError::Timeout) => false,
                },
            });
            if finished {
                break;
            }
            if raised.is_none() {
                let checked = py.check_signals().and_then(|()| tick(py));
                if let Err(e) = checked {
                    raised = Some(e);
                    stop.store(true, Ordering::SeqCst);
                }
            }
        }
        py.detach(|| handle.join())
    });
    if let Some(e) = raised {
        return Err(e);
    }
    match outcome {
        Ok(Ok(value)) => {
            tick(py)?;
            Ok(value)
        }
        Ok(Err(panic)) | Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(Failure::internal(format!("internal error (please report): {what}")).into())
        }
    }
}
