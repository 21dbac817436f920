//! Mapping staging buffers for reading.

use crate::device::GpuError;

/// Maps the first `size` bytes of each buffer (`MAP_READ`), waits for the GPU once, and copies them out.
/// Sizes of 0 are skipped (an empty vector). Every buffer is unmapped again before returning.
pub(crate) fn read_buffers(
    device: &wgpu::Device,
    buffers: &[(&wgpu::Buffer, u64)],
) -> Result<Vec<Vec<u8>>, GpuError> {
    let (sender, receiver) = std::sync::mpsc::channel();
    let mut pending = 0;
    for (i, &(buffer, size)) in buffers.iter().enumerate() {
        if size == 0 {
            continue;
        }
        let sender = sender.clone();
        buffer
            .slice(..size)
            .map_async(wgpu::MapMode::Read, move |result| {
                // The receiver outlives every callback: poll below waits for all of them.
                let _ = sender.send((i, result));
            });
        pending += 1;
    }
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let mut out = vec![Vec::new(); buffers.len()];
    let mut failure = None;
    for _ in 0..pending {
        let (i, result) = receiver
            .recv()
            .map_err(|_| GpuError::Readback("a map callback was dropped".into()))?;
        match result {
            Ok(()) => {
                let (buffer, size) = buffers[i];
                match buffer.slice(..size).get_mapped_range() {
                    Ok(view) => out[i] = view.to_vec(),
                    Err(e) => failure = Some(e.to_string()),
                }
                buffer.unmap();
            }
            Err(e) => failure = Some(e.to_string()),
        }
    }
    match failure {
        Some(reason) => Err(GpuError::Readback(reason)),
        None => Ok(out),
    }
}
