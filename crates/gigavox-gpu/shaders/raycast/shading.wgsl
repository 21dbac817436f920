// Phong from the bricks' precomputed normals (gigavox::render::shading), a headlight; and the scattering
// model's phase function and light (gigavox::render::light).

// shading::coherence: κ from the mean normal's squared length.
fn coherence(normal_len2: f32) -> f32 {
    let k = min(normal_len2 * (1.0 / (COHERENT_NORMAL_LENGTH * COHERENT_NORMAL_LENGTH)), 1.0);
    var kappa = 1.0;
    for (var i = 0; i < COHERENCE_EXPONENT / 2; i = i + 1) {
        kappa = kappa * k;
    }
    return kappa;
}

// shading::phong: `normal` the interpolated normal field (brick space), faded by its coherence.
fn phong(rgb: vec3<f32>, normal: vec3<f32>, gradient_scale: vec3<f32>, view_dir: vec3<f32>) -> vec3<f32> {
    let gradient = normal * gradient_scale;
    let len2 = dot(gradient, gradient);
    if len2 < MIN_GRADIENT_SQUARED {
        return rgb;
    }
    let kappa = coherence(dot(normal, normal));
    let cos_angle = abs(dot(gradient, view_dir) / sqrt(len2));
    let diffuse = AMBIENT + DIFFUSE * (0.5 + (cos_angle - 0.5) * kappa);
    let specular = SPECULAR * kappa * pow(cos_angle, f32(SHININESS));
    return min(rgb * diffuse + vec3<f32>(specular), vec3<f32>(1.0));
}

// light::relative_phase: the Henyey–Greenstein phase function relative to an isotropic one, 4π·p(cos θ).
fn relative_phase(g: f32, cos_theta: f32) -> f32 {
    let g2 = g * g;
    let d = 1.0 + g2 - 2.0 * g * cos_theta;
    return (1.0 - g2) / (d * sqrt(d));
}

// light::LightConstants::phase_towards: the relative phase towards an eye looking along view_dir, once per
// ray.
fn phase_towards(view_dir: vec3<f32>) -> f32 {
    return relative_phase(frame.light_params.y, dot(frame.light_direction.xyz, view_dir));
}

// light::LightConstants::scatter: the light scattered towards the eye by albedo rgb where the light's
// transmittance is `transmittance` (`phase` from phase_towards), plus the ambient and emitted light.
fn scatter_light(rgb: vec3<f32>, phase: f32, transmittance: f32) -> vec3<f32> {
    let light = frame.light_radiance.xyz * (phase * transmittance) + vec3<f32>(frame.light_params.x + frame.light_params.z);
    return rgb * light;
}
