//! Parsers for the value syntax of the view options: `x,y,z` triples, `WxH` sizes, `16MiB` byte sizes.
//! The command line's flags, the web viewer's URL and the Python package's size strings read them. Each
//! returns a message that names what was expected, for clap to print as a one-line usage error.

use glam::Vec3;

/// `x,y,z` as three finite numbers.
pub fn vec3(s: &str) -> Result<Vec3, String> {
    let v = numbers::<f32>(s, 3, "x,y,z")?;
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// `a,b` as two finite numbers (`--window lo,hi`).
pub fn pair(s: &str) -> Result<[f64; 2], String> {
    let v = numbers::<f64>(s, 2, "lo,hi")?;
    Ok([v[0], v[1]])
}

/// `x,y,z` as three positive integers (`--dims`).
pub fn dims(s: &str) -> Result<[u64; 3], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected X,Y,Z (three positive integers), got {s:?}"
        ));
    }
    let mut out = [0u64; 3];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p
            .trim()
            .parse()
            .ok()
            .filter(|&v| v > 0)
            .ok_or_else(|| format!("expected X,Y,Z (three positive integers), got {s:?}"))?;
    }
    Ok(out)
}

/// `x,y,z` spacing: three positive finite numbers.
pub fn spacing(s: &str) -> Result<[f64; 3], String> {
    let v = numbers::<f64>(s, 3, "sx,sy,sz")?;
    if v.iter().any(|&x| x <= 0.0) {
        return Err(format!("spacing must be positive, got {s:?}"));
    }
    Ok([v[0], v[1], v[2]])
}

/// `r,g,b,a` in [0,1] (`--background`), returned premultiplied.
pub fn rgba(s: &str) -> Result<[f32; 4], String> {
    let v = numbers::<f32>(s, 4, "r,g,b,a")?;
    if v.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(format!("colour channels must be in [0,1], got {s:?}"));
    }
    Ok([v[0] * v[3], v[1] * v[3], v[2] * v[3], v[3]])
}

/// `--light DIR[,R,G,B]`: a direction towards the light (three numbers, not all zero), and optionally
/// its radiance per channel (≥ 0; white, 1, if absent).
pub fn light(s: &str) -> Result<crate::options::LightSpec, String> {
    let expected = || {
        format!(
            "expected X,Y,Z or X,Y,Z,R,G,B (a direction towards the light, then its colour), got {s:?}"
        )
    };
    let v: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(expected)?;
    if v.len() != 3 && v.len() != 6 {
        return Err(expected());
    }
    let direction = Vec3::new(v[0], v[1], v[2]);
    if direction.length_squared() <= 0.0 {
        return Err(format!("the light's direction must not be zero, got {s:?}"));
    }
    let radiance = if v.len() == 6 {
        [v[3], v[4], v[5]]
    } else {
        [1.0; 3]
    };
    if radiance.iter().any(|&c| c < 0.0) {
        return Err(format!(
            "the light's colour must be ≥ 0 per channel, got {s:?}"
        ));
    }
    Ok(crate::options::LightSpec {
        direction,
        radiance,
    })
}

/// `--shadow-cone DEGREES|off`: the light's angular size, or no shadows.
pub fn shadow_cone(s: &str) -> Result<ShadowCone, String> {
    if s.trim().eq_ignore_ascii_case("off") {
        return Ok(ShadowCone(None));
    }
    s.trim()
        .parse::<f32>()
        .ok()
        .filter(|a| (0.0..90.0).contains(a))
        .map(|a| ShadowCone(Some(a)))
        .ok_or_else(|| format!("expected an angle in [0, 90) degrees or \"off\", got {s:?}"))
}

/// A parsed `--shadow-cone`: the angle in degrees, `None` for "off" (a type of its own, since a bare
/// `Option` reads as "the flag may be absent" to argument parsers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowCone(pub Option<f32>);

impl std::fmt::Display for ShadowCone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(a) => write!(f, "{a}"),
            None => f.write_str("off"),
        }
    }
}

/// `WxH` image size.
pub fn size(s: &str) -> Result<(u32, u32), String> {
    let err = || format!("expected WIDTHxHEIGHT such as 512x512, got {s:?}");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(err)?;
    let w: u32 = w.trim().parse().map_err(|_| err())?;
    let h: u32 = h.trim().parse().map_err(|_| err())?;
    let max = super::MAX_IMAGE_EDGE;
    if w == 0 || h == 0 || w > max || h > max {
        return Err(format!(
            "image size must be between 1x1 and {max}x{max}, got {s:?}"
        ));
    }
    Ok((w, h))
}

/// An instance grid `AxBxC` (each 1..=4096).
pub fn grid(s: &str) -> Result<[u32; 3], String> {
    let err = || format!("expected AxBxC such as 2x2x2, got {s:?}");
    let parts: Vec<&str> = s.split(['x', 'X']).collect();
    if parts.len() != 3 {
        return Err(err());
    }
    let mut out = [0u32; 3];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p.trim().parse().map_err(|_| err())?;
        if !(1..=4096).contains(o) {
            return Err(format!("instance counts must be 1 to 4096, got {s:?}"));
        }
    }
    Ok(out)
}

/// Byte sizes: `4096`, `64KiB`, `16MiB`, `2GiB` (also `KB`/`MB`/`GB`, taken as binary).
pub fn bytes(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !c.is_ascii_digit() && c != '.')
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num
        .parse()
        .map_err(|_| format!("expected a size such as 256MiB, got {s:?}"))?;
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1u64,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        _ => {
            return Err(format!(
                "unknown size unit in {s:?} (use B, KiB, MiB or GiB)"
            ));
        }
    };
    Ok((value * scale as f64) as u64)
}

fn numbers<T: std::str::FromStr + Copy + Into<f64>>(
    s: &str,
    count: usize,
    shape: &str,
) -> Result<Vec<T>, String> {
    let parts: Vec<&str> = s.split(',').collect();
    let err = || format!("expected {shape} ({count} comma-separated numbers), got {s:?}");
    if parts.len() != count {
        return Err(err());
    }
    parts
        .iter()
        .map(|p| {
            p.trim()
                .parse::<T>()
                .ok()
                .filter(|v| (*v).into().is_finite())
                .ok_or_else(err)
        })
        .collect()
}

/// `--amplify AMPLITUDE[,SCALE[,OCTAVES]]`.
pub fn amplify(s: &str) -> Result<crate::render::amplify::Amplify, String> {
    crate::render::amplify::Amplify::parse(s).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        assert_eq!(vec3("1,2.5,-3").unwrap(), Vec3::new(1.0, 2.5, -3.0));
        assert!(vec3("1,2").is_err());
        assert!(vec3("1,nan,2").is_err());
        assert!(vec3("a,b,c").is_err());
        assert_eq!(size("640x480").unwrap(), (640, 480));
        assert!(size("0x10").is_err() && size("640").is_err());
        assert_eq!(bytes("16MiB").unwrap(), 16 << 20);
        assert_eq!(bytes("512").unwrap(), 512);
        assert!(bytes("12parsecs").is_err());
        assert_eq!(dims("100,37,64").unwrap(), [100, 37, 64]);
        assert!(dims("100,0,64").is_err());
        assert!(spacing("1,1,-1").is_err());
        assert_eq!(rgba("1,0,0,0.5").unwrap(), [0.5, 0.0, 0.0, 0.5]);
    }
}
