//! Mapping staging buffers for reading, without waiting: [`PendingRead::start`] asks for the mappings,
//! their callbacks fire when the GPU is done (during `Device::poll` natively, from the browser's event
//! loop on the web), and [`PendingRead::take`] copies the bytes out once [`PendingRead::ready`]. The
//! blocking [`read_buffers`] is the same path with a wait in the middle.

use std::sync::{Arc, Mutex};

use crate::device::GpuError;

/// Per buffer: `None` until its map callback fires, then the mapping's outcome.
type MapResults = Arc<Mutex<Vec<Option<Result<(), String>>>>>;

/// Mappings asked for and not yet taken. Each buffer stays mapped (unusable by the GPU) until
/// [`PendingRead::take`]; dropping it unmapped leaves the buffers mapped, so owners take it or unmap.
#[derive(Debug)]
pub(crate) struct PendingRead {
    buffers: Vec<(wgpu::Buffer, u64)>,
    /// Sizes of 0 are done from the start.
    results: MapResults,
}

impl PendingRead {
    /// Maps the first `size` bytes of each buffer (`MAP_READ`); nothing waits.
    pub(crate) fn start(buffers: &[(&wgpu::Buffer, u64)]) -> Self {
        let results = Arc::new(Mutex::new(
            buffers
                .iter()
                .map(|&(_, size)| (size == 0).then_some(Ok(())))
                .collect::<Vec<_>>(),
        ));
        for (i, &(buffer, size)) in buffers.iter().enumerate() {
            if size == 0 {
                continue;
            }
            let results = results.clone();
            buffer
                .slice(..size)
                .map_async(wgpu::MapMode::Read, move |result| {
                    if let Ok(mut r) = results.lock() {
                        r[i] = Some(result.map_err(|e| e.to_string()));
                    }
                });
        }
        Self {
            buffers: buffers.iter().map(|&(b, s)| (b.clone(), s)).collect(),
            results,
        }
    }

    /// Every callback has fired.
    pub(crate) fn ready(&self) -> bool {
        self.results
            .lock()
            .is_ok_and(|r| r.iter().all(Option::is_some))
    }

    /// The bytes of each buffer (empty for sizes of 0), every buffer unmapped again. Call once
    /// [`Self::ready`].
    pub(crate) fn take(self) -> Result<Vec<Vec<u8>>, GpuError> {
        let results = self
            .results
            .lock()
            .map_err(|_| GpuError::Readback("a map callback panicked".into()))?
            .clone();
        let mut out = vec![Vec::new(); self.buffers.len()];
        let mut failure = None;
        for (i, ((buffer, size), result)) in self.buffers.iter().zip(results).enumerate() {
            if *size == 0 {
                continue;
            }
            match result {
                Some(Ok(())) => {
                    match buffer.slice(..*size).get_mapped_range() {
                        Ok(view) => out[i] = view.to_vec(),
                        Err(e) => failure = Some(e.to_string()),
                    }
                    buffer.unmap();
                }
                Some(Err(e)) => failure = Some(e),
                None => failure = Some("a mapping was taken before it was done".into()),
            }
        }
        match failure {
            Some(reason) => Err(GpuError::Readback(reason)),
            None => Ok(out),
        }
    }
}

/// Maps the first `size` bytes of each buffer (`MAP_READ`), waits for the GPU once, and copies them out.
/// Sizes of 0 are skipped (an empty vector). Every buffer is unmapped again before returning. Native only
/// in practice: a browser fires the callbacks only after the calling task returns.
pub(crate) fn read_buffers(
    device: &wgpu::Device,
    buffers: &[(&wgpu::Buffer, u64)],
) -> Result<Vec<Vec<u8>>, GpuError> {
    let pending = PendingRead::start(buffers);
    wait(device)?;
    // A device shared by threads: another thread's poll may have collected these callbacks and still be
    // running them when ours returns. Look again briefly before calling a callback lost.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while !pending.ready() {
        if std::time::Instant::now() > deadline {
            return Err(GpuError::Readback("a map callback was dropped".into()));
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
        wait(device)?;
    }
    pending.take()
}

/// Waits until the device has finished all submitted work and fired its callbacks.
pub(crate) fn wait(device: &wgpu::Device) -> Result<(), GpuError> {
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map(|_| ())
        .map_err(|e| GpuError::Readback(e.to_string()))
}
