//! Buffers sized by the image — colours, depths, their staging, a still's ray states — and the ray
//! caster's bind groups over them and the pools.

use super::raycast::whole;
use super::{GpuBackend, RAY_STATE_BYTES};
use crate::device::GpuError;
use crate::shaders::RAYCAST_WORKGROUP;

/// Buffers sized by the image: recreated when the view's size changes.
#[derive(Debug)]
pub(super) struct ImageTargets {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) rgba: wgpu::Buffer,
    pub(super) depth: wgpu::Buffer,
    pub(super) staging: wgpu::Buffer,
    /// Interactive frames: the ray-state binding is the backend's one-element dummy.
    pub(super) bind_group: wgpu::BindGroup,
    /// Still passes: the per-pixel ray states, created by the first still pass at this size (interactive
    /// use never pays for them) and kept across passes; a new size starts a new still.
    pub(super) still: Option<StillTargets>,
}

#[derive(Debug)]
pub(super) struct StillTargets {
    pub(super) rays: wgpu::Buffer,
    pub(super) bind_group: wgpu::BindGroup,
}

impl GpuBackend {
    /// The image buffers and the ray caster's bind group for a `width × height` image.
    pub(super) fn targets(&mut self, width: u32, height: u32) -> Result<&ImageTargets, GpuError> {
        if self
            .targets
            .as_ref()
            .is_some_and(|t| t.width == width && t.height == height)
        {
            return Ok(self.targets.as_ref().expect("checked above"));
        }
        let workgroups = width
            .div_ceil(RAYCAST_WORKGROUP[0])
            .max(height.div_ceil(RAYCAST_WORKGROUP[1]));
        if workgroups > self.max_workgroups {
            return Err(GpuError::ImageTooLarge {
                width,
                height,
                workgroups,
                limit: self.max_workgroups,
            });
        }
        let pixels = width as u64 * height as u64;
        let rgba_bytes = self.max_binding.check("image", pixels * 16)?;
        let depth_bytes = pixels * 4;
        let max_buffer = self.device.limits().max_buffer_size;
        if rgba_bytes + depth_bytes > max_buffer {
            return Err(GpuError::BufferTooLarge {
                what: "image staging",
                bytes: rgba_bytes + depth_bytes,
                limit_name: "max_buffer_size",
                limit: max_buffer,
            });
        }
        let buffer = |label: &str, size: u64| {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        let rgba = buffer("image rgba", rgba_bytes);
        let depth = buffer("image depth", depth_bytes);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("image staging"),
            size: rgba_bytes + depth_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = self.raycast_bind_group(&rgba, &depth, &self.pools.dummy_rays);
        Ok(self.targets.insert(ImageTargets {
            width,
            height,
            rgba,
            depth,
            staging,
            bind_group,
            still: None,
        }))
    }

    /// The ray states of a still at the current targets' size, created zeroed (every ray
    /// `RAY_FRESH`) on first use.
    pub(super) fn still_targets(&mut self) -> Result<(), GpuError> {
        let targets = self.targets.as_ref().expect("targets() ran first");
        if targets.still.is_some() {
            return Ok(());
        }
        let pixels = targets.width as u64 * targets.height as u64;
        let bytes = self
            .max_binding
            .check("ray states", pixels * RAY_STATE_BYTES)?;
        // wgpu zero-initialises new buffers: a still that has not started.
        let rays = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ray states"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = self.raycast_bind_group(&targets.rgba, &targets.depth, &rays);
        let targets = self.targets.as_mut().expect("checked above");
        targets.still = Some(StillTargets { rays, bind_group });
        Ok(())
    }

    fn raycast_bind_group(
        &self,
        rgba: &wgpu::Buffer,
        depth: &wgpu::Buffer,
        rays: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raycast"),
            layout: &self.raycast.layout,
            entries: &[
                whole(0, &self.frame_uniforms),
                whole(1, &self.pools.nodes),
                whole(2, &self.pools.ranges),
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&self.pools.brick_view),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: wgpu::BindingResource::Sampler(&self.pools.sampler),
                },
                whole(5, &self.pools.tf),
                whole(6, &self.pools.tile_used),
                whole(7, &self.pools.slot_used),
                whole(8, &self.pools.request_flags),
                whole(9, rgba),
                whole(10, depth),
                wgpu::BindGroupEntry {
                    binding: 12,
                    resource: wgpu::BindingResource::TextureView(&self.pools.normal_view),
                },
                whole(13, rays),
                whole(14, &self.feedback.order.first),
            ],
        })
    }
}
