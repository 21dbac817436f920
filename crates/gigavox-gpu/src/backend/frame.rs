//! One frame on the device, never waiting: submit the rays and the compaction and map the image, counts
//! and stats ([`GpuBackend::submit`]); once mapped, copy only the lists' first `count` entries and map
//! those; once mapped, assemble the [`Frame`] ([`GpuBackend::advance`]).

use web_time::Instant;

use gigavox::backend::Frame;
use gigavox::pool::{Feedback, Request, RequestKind};
use gigavox::render::{Image, RenderStats, View};

use super::GpuBackend;
use super::raycast::frame_uniforms;
use crate::device::GpuError;
use crate::readback::{self, PendingRead};
use crate::shaders::{
    NO_DEPTH, RAYCAST_WORKGROUP, REQUEST_FLAG_BITS, STAT_DESCENTS, STAT_LEVELS, STAT_RAYS,
    STAT_SAMPLES, STAT_SHADOW_CONES, STAT_STOPPED, STATS_LEN,
};
use crate::uniforms::CompactKey;

#[derive(Debug, Clone, Copy)]
pub(super) struct Job {
    frame: u32,
    width: u32,
    height: u32,
    still: bool,
    /// Bytes of the image's colours in the image staging buffer (its depths follow).
    rgba_bytes: u64,
    start: Instant,
}

/// A frame submitted and not yet read back: the two mappings of a frame, in order.
#[derive(Debug)]
pub(super) enum InFlight {
    /// The rays and the compaction are submitted; the image, the list counts and the stats are being
    /// mapped.
    Rays { job: Job, read: PendingRead },
    /// The lists' first `count` entries (and a still pass's keys) are being mapped.
    Lists {
        job: Job,
        image: Vec<u8>,
        meta: Vec<u32>,
        /// Per list: byte offset and length in the list staging buffer.
        spans: [(u64, u64); 3],
        read: PendingRead,
    },
}

impl GpuBackend {
    /// An interactive frame (`still: None`), or a pass of a still (`Some(restart)`: `true` starts it
    /// again, every ray fresh), waiting for its results: [`Self::submit`], then [`Self::advance`] after
    /// each wait for the device.
    pub(super) fn render_frame(
        &mut self,
        view: &View,
        frame: u32,
        still: Option<bool>,
    ) -> Result<Frame, GpuError> {
        self.submit(view, frame, still)?;
        loop {
            readback::wait(&self.device)?;
            if let Some(frame) = self.advance()? {
                return Ok(frame);
            }
        }
    }

    /// Records and submits the rays and the compaction of a frame and asks for the mapping of its image,
    /// counts and stats; nothing waits. At most one frame is in flight.
    pub(super) fn submit(
        &mut self,
        view: &View,
        frame: u32,
        still: Option<bool>,
    ) -> Result<(), GpuError> {
        if self.in_flight.is_some() {
            return Err(GpuError::Readback(
                "a frame was submitted while the previous one was still in flight".into(),
            ));
        }
        let start = Instant::now();
        let mut uniforms = frame_uniforms(view, &self.info, &self.layout, frame)?;
        uniforms.still = u32::from(still.is_some());
        self.upload_tf(&view.tf);
        self.queue
            .write_buffer(&self.frame_uniforms, 0, bytemuck::bytes_of(&uniforms));
        self.queue.write_buffer(
            &self.compact_key,
            0,
            bytemuck::bytes_of(&CompactKey {
                key: frame,
                pad0: 0,
                pad1: 0,
                pad2: 0,
            }),
        );
        let (width, height) = (view.width, view.height);
        self.targets(width, height)?;
        if still.is_some() {
            self.still_targets()?;
        }
        let targets = self.targets.as_ref().expect("created by targets()");
        let rgba_bytes = targets.rgba.size();
        let depth_bytes = targets.depth.size();

        // Submission 1: rays, compaction, and the copies of everything of known size.
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(
            &self.feedback.order.first,
            self.feedback.stats_offset,
            Some(STATS_LEN as u64 * 4),
        );
        let bind_group = match (still, &targets.still) {
            (Some(restart), Some(still_targets)) => {
                if restart {
                    // All RAY_FRESH: the still starts again from the eye.
                    encoder.clear_buffer(&still_targets.rays, 0, None);
                }
                &still_targets.bind_group
            }
            _ => &targets.bind_group,
        };
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("raycast + compaction"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.raycast.pipeline);
            pass.set_bind_group(0, bind_group, &[]);
            pass.dispatch_workgroups(
                width.div_ceil(RAYCAST_WORKGROUP[0]),
                height.div_ceil(RAYCAST_WORKGROUP[1]),
                1,
            );
            for plan in self.feedback.lists.plans() {
                plan.encode(&self.feedback.compactor, &mut pass);
            }
            if still.is_some() {
                pass.set_pipeline(&self.feedback.order.gather);
                for (bind_group, grid, _) in &self.feedback.order.gathers {
                    pass.set_bind_group(0, bind_group, &[]);
                    pass.dispatch_workgroups(grid[0], grid[1], 1);
                }
            }
        }
        encoder.copy_buffer_to_buffer(&targets.rgba, 0, &targets.staging, 0, rgba_bytes);
        encoder.copy_buffer_to_buffer(&targets.depth, 0, &targets.staging, rgba_bytes, depth_bytes);
        for (i, plan) in self.feedback.lists.plans().into_iter().enumerate() {
            let (buffer, offset) = plan.count();
            encoder.copy_buffer_to_buffer(
                buffer,
                offset,
                &self.feedback.meta_staging,
                i as u64 * 4,
                4,
            );
        }
        encoder.copy_buffer_to_buffer(
            &self.feedback.order.first,
            self.feedback.stats_offset,
            &self.feedback.meta_staging,
            12,
            STATS_LEN as u64 * 4,
        );
        self.queue.submit([encoder.finish()]);
        let read = PendingRead::start(&[
            (&targets.staging, rgba_bytes + depth_bytes),
            (
                &self.feedback.meta_staging,
                self.feedback.meta_staging.size(),
            ),
        ]);
        self.in_flight = Some(InFlight::Rays {
            job: Job {
                frame,
                width,
                height,
                still: still.is_some(),
                rgba_bytes,
                start,
            },
            read,
        });
        Ok(())
    }

    /// Moves the frame in flight on as far as its mappings allow, never waiting: once the image and
    /// counts are mapped, submits the copies of the lists' first `count` entries (and, in a still pass,
    /// their keys) and maps those; once they are mapped, returns the frame. `None`: not yet (or nothing
    /// in flight).
    pub(super) fn advance(&mut self) -> Result<Option<Frame>, GpuError> {
        match self.in_flight.take() {
            None => Ok(None),
            Some(InFlight::Rays { job, read }) if read.ready() => {
                let data = read.take()?;
                self.submit_lists(job, data).map(|()| None)
            }
            Some(InFlight::Lists {
                job,
                image,
                meta,
                spans,
                read,
            }) if read.ready() => {
                let lists = read.take()?;
                Ok(Some(self.frame_of(job, &image, &meta, spans, &lists)))
            }
            waiting => {
                self.in_flight = waiting;
                Ok(None)
            }
        }
    }

    /// Submission 2: only the first `count` entries of each list travel back.
    fn submit_lists(&mut self, job: Job, mut data: Vec<Vec<u8>>) -> Result<(), GpuError> {
        let meta: Vec<u32> = bytemuck::pod_collect_to_vec(&data[1]);
        let counts = [meta[0], meta[1], meta[2]];
        for (plan, &count) in self.feedback.lists.plans().into_iter().zip(&counts) {
            if count > plan.len() {
                return Err(GpuError::Readback(format!(
                    "a compaction counted {count} of {} elements",
                    plan.len()
                )));
            }
        }
        let mut encoder = self.device.create_command_encoder(&Default::default());
        let mut offset = 0u64;
        let mut spans = [(0u64, 0u64); 3];
        for (i, (plan, &count)) in self
            .feedback
            .lists
            .plans()
            .into_iter()
            .zip(&counts)
            .enumerate()
        {
            let bytes = count as u64 * 4;
            if bytes > 0 {
                encoder.copy_buffer_to_buffer(
                    plan.list(),
                    0,
                    &self.feedback.list_staging,
                    offset,
                    bytes,
                );
                if job.still {
                    let section = self.feedback.order.gathers[i].2 as u64 * 4;
                    encoder.copy_buffer_to_buffer(
                        &self.feedback.order.keys,
                        section,
                        &self.feedback.order.key_staging,
                        offset,
                        bytes,
                    );
                }
            }
            spans[i] = (offset, bytes);
            offset += bytes;
        }
        self.queue.submit([encoder.finish()]);
        let mut staged = vec![(&self.feedback.list_staging, offset)];
        if job.still {
            staged.push((&self.feedback.order.key_staging, offset));
        }
        let read = PendingRead::start(&staged);
        self.in_flight = Some(InFlight::Lists {
            job,
            image: std::mem::take(&mut data[0]),
            meta,
            spans,
            read,
        });
        Ok(())
    }

    /// The frame from its mapped image, counts and stats (`meta`) and lists.
    fn frame_of(
        &self,
        job: Job,
        image: &[u8],
        meta: &[u32],
        spans: [(u64, u64); 3],
        lists: &[Vec<u8>],
    ) -> Frame {
        let Job {
            frame,
            width,
            height,
            rgba_bytes,
            start,
            ..
        } = job;
        let still = job.still.then_some(());
        let offset = spans[2].0 + spans[2].1;
        let counts = [meta[0], meta[1], meta[2]];
        let list = |i: usize| -> Vec<u32> {
            let (start, bytes) = spans[i];
            let words = |k: usize| -> Vec<u32> {
                bytemuck::pod_collect_to_vec(&lists[k][start as usize..(start + bytes) as usize])
            };
            let entries = words(0);
            if still.is_none() {
                return entries;
            }
            // Ray order: by the first pixel that needed the entry; ties (one ray's needs) in index
            // order, as compacted (the sort is stable).
            let mut keyed: Vec<(u32, u32)> = words(1).into_iter().zip(entries).collect();
            keyed.sort_by_key(|&(key, _)| key);
            keyed.into_iter().map(|(_, entry)| entry).collect()
        };
        let used_tiles = list(0);
        let used_slots = list(1);
        let mask = (1u32 << REQUEST_FLAG_BITS) - 1;
        let mut requests = Vec::with_capacity(counts[2] as usize);
        for entry in list(2) {
            let node = entry >> REQUEST_FLAG_BITS;
            for kind in [RequestKind::Subdivide, RequestKind::Brick] {
                if entry & mask & kind.flag() as u32 != 0 {
                    requests.push(Request { node, kind });
                }
            }
        }

        let pixels = (width * height) as usize;
        let rgba: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&image[..rgba_bytes as usize]);
        let depth: Vec<f32> =
            bytemuck::pod_collect_to_vec::<u8, f32>(&image[rgba_bytes as usize..])
                .into_iter()
                .map(|d| if d == NO_DEPTH { f32::INFINITY } else { d })
                .collect();
        debug_assert_eq!(rgba.len(), pixels);
        let stats_words = &meta[3..];
        let levels = self.info.tree.depth as usize;
        let stats = RenderStats {
            rays: stats_words[STAT_RAYS as usize] as u64,
            samples: stats_words[STAT_SAMPLES as usize] as u64,
            descents: stats_words[STAT_DESCENTS as usize] as u64,
            // Every GPU ray descends from the root.
            descents_reused: 0,
            nodes_visited: stats_words[STAT_LEVELS as usize..STAT_LEVELS as usize + levels]
                .iter()
                .map(|&v| v as u64)
                .collect(),
            // Zero in interactive frames: only still passes stop rays.
            rays_stopped: stats_words[STAT_STOPPED as usize] as u64,
            shadow_cones: stats_words[STAT_SHADOW_CONES as usize] as u64,
            seconds: start.elapsed().as_secs_f64(),
        };
        Frame {
            image: Image {
                width,
                height,
                rgba,
                depth,
            },
            feedback: Feedback {
                frame,
                used_tiles,
                used_slots,
                requests,
                prefetch: Vec::new(),
                // The feedback proper: three counts and the compacted lists, in a still pass with
                // one key per entry for their ray order.
                bytes_read_back: 12 + offset * (1 + u64::from(still.is_some())),
            },
            stats,
        }
    }
}
