//! A renderer's session, lent to one call at a time.
//!
//! A `Renderer` may be shared by Python threads. Its session (pools, ray states) is used by one call at
//! a time, and the others wait — with the GIL released, so the thread rendering (which needs the GIL
//! for lazy reads, progress and signals) is never blocked by a thread waiting for it. The session moves
//! out of the slot for the call ([`SessionSlot::take`]) and back when the returned [`Lease`] drops, so
//! no lock guard is held across the GIL or across threads.
//!
//! Invariant: `busy` is true exactly while a [`Lease`] exists; the session is then in the lease, and
//! the slot holds `None`.

use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Duration;

use pyo3::prelude::*;

use crate::errors::Failure;

/// How often a waiting thread wakes to run Python's signal handlers (Ctrl-C while waiting).
const POLL: Duration = Duration::from_millis(50);

#[derive(Debug)]
struct State<S> {
    busy: bool,
    session: Option<S>,
}

/// See the module docs.
#[derive(Debug)]
pub struct SessionSlot<S> {
    state: Mutex<State<S>>,
    freed: Condvar,
}

/// The session of one call (`None` until the call makes one); returned to the slot on drop.
#[derive(Debug)]
pub struct Lease<'a, S> {
    slot: &'a SessionSlot<S>,
    pub session: Option<S>,
}

impl<S: Send> SessionSlot<S> {
    pub fn new() -> Self {
        Self {
            state: Mutex::new(State {
                busy: false,
                session: None,
            }),
            freed: Condvar::new(),
        }
    }

    fn lock(&self) -> Result<MutexGuard<'_, State<S>>, Failure> {
        self.state
            .lock()
            .map_err(|_| Failure::internal("renderer state is poisoned"))
    }

    /// Waits (without the GIL) until no other call uses the session, then lends it.
    pub fn take(&self, py: Python<'_>) -> PyResult<Lease<'_, S>> {
        loop {
            let taken = py.detach(|| -> Result<Option<Option<S>>, Failure> {
                let mut state = self.lock()?;
                if state.busy {
                    state = self
                        .freed
                        .wait_timeout(state, POLL)
                        .map_err(|_| Failure::internal("renderer state is poisoned"))?
                        .0;
                }
                if state.busy {
                    return Ok(None);
                }
                state.busy = true;
                Ok(Some(state.session.take()))
            })?;
            match taken {
                Some(session) => {
                    return Ok(Lease {
                        slot: self,
                        session,
                    });
                }
                None => py.check_signals()?,
            }
        }
    }
}

impl<S> Drop for Lease<'_, S> {
    fn drop(&mut self) {
        // A poisoned lock means a panic while holding it, which the code above cannot do; recover the
        // state rather than leave every later call waiting forever.
        let mut state = self
            .slot
            .state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        state.session = self.session.take();
        state.busy = false;
        drop(state);
        self.slot.freed.notify_one();
    }
}
