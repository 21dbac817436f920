// The camera's rays (gigavox::render::camera): one per pixel through its centre plus the sub-pixel
// jitter of a supersampled still, perspective or orthographic, through a thin lens with depth of field
// (gigavox::render::lens), and the cone a pixel's ray widens by.

struct Ray {
    origin: vec3<f32>,
    direction: vec3<f32>,
}

// 1/d with zero components replaced by a huge finite value: WGSL does not guarantee IEEE infinities, and
// a huge value never bounds an entry or exit distance, as ±∞ does on the CPU.
fn safe_recip(d: vec3<f32>) -> vec3<f32> {
    let big = vec3<f32>(HUGE_RECIPROCAL);
    return select(vec3<f32>(1.0) / d, big, d == vec3<f32>(0.0));
}

// RayGenerator::ray_at: the pinhole ray.
fn pinhole_ray(px: u32, py: u32) -> Ray {
    let sx = (2.0 * (f32(px) + frame.subpixel_x) / f32(frame.width) - 1.0) * frame.half_width;
    let sy = (1.0 - 2.0 * (f32(py) + frame.subpixel_y) / f32(frame.height)) * frame.half_height;
    if frame.orthographic != 0u {
        return Ray(frame.eye.xyz + frame.right.xyz * sx + frame.up.xyz * sy, frame.forward.xyz);
    }
    return Ray(frame.eye.xyz, normalize(frame.forward.xyz + frame.right.xyz * sx + frame.up.xyz * sy));
}

// RayGenerator::ray_through_lens: from the lens point (lens_x, lens_y) through the point where the pinhole
// ray meets the focal plane at depth `focus`; the pinhole ray itself at the lens centre.
fn camera_ray(px: u32, py: u32) -> Ray {
    let pinhole = pinhole_ray(px, py);
    if frame.lens_x == 0.0 && frame.lens_y == 0.0 {
        return pinhole;
    }
    let focal_point = pinhole.origin + pinhole.direction * (frame.focus / dot(pinhole.direction, frame.forward.xyz));
    let origin = pinhole.origin + frame.right.xyz * frame.lens_x + frame.up.xyz * frame.lens_y;
    return Ray(origin, normalize(focal_point - origin));
}

// lod::Lod::footprint: the pixel cone plus, with a lens, the circle of confusion coc_scale·|t − focus|.
fn cone(t: f32) -> f32 {
    let pixel = frame.cone_base + frame.cone_slope * t;
    if frame.coc_scale > 0.0 {
        return pixel + frame.coc_scale * abs(t - frame.focus);
    }
    return pixel;
}
