// The camera's rays (gigavox::render::camera): one per pixel through its centre plus the sub-pixel
// jitter of a supersampled still, perspective or orthographic, and the cone a pixel's ray widens by.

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

fn camera_ray(px: u32, py: u32) -> Ray {
    let sx = (2.0 * (f32(px) + frame.subpixel_x) / f32(frame.width) - 1.0) * frame.half_width;
    let sy = (1.0 - 2.0 * (f32(py) + frame.subpixel_y) / f32(frame.height)) * frame.half_height;
    if frame.orthographic != 0u {
        return Ray(frame.eye.xyz + frame.right.xyz * sx + frame.up.xyz * sy, frame.forward.xyz);
    }
    return Ray(frame.eye.xyz, normalize(frame.forward.xyz + frame.right.xyz * sx + frame.up.xyz * sy));
}

fn cone(t: f32) -> f32 {
    return frame.cone_base + frame.cone_slope * t;
}
