// Phong from the bricks' precomputed normals (gigavox::render::shading), a headlight.

fn phong(rgb: vec3<f32>, gradient: vec3<f32>, view_dir: vec3<f32>) -> vec3<f32> {
    let len2 = dot(gradient, gradient);
    if len2 < MIN_GRADIENT_SQUARED {
        return rgb;
    }
    let cos_angle = abs(dot(gradient, view_dir) / sqrt(len2));
    let diffuse = AMBIENT + DIFFUSE * cos_angle;
    let specular = SPECULAR * pow(cos_angle, f32(SHININESS));
    return min(rgb * diffuse + vec3<f32>(specular), vec3<f32>(1.0));
}
