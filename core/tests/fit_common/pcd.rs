//! A minimal PCD reader for the test captures in `data/` (PCD v0.7, `DATA binary` or
//! `binary_compressed`, float32 `x y z` plus any other 4-byte fields). `binary_compressed` is
//! LZF (liblzf's format: literal runs and back references) of the fields stored one after the
//! other. Test scaffolding only: the project's file readers live in `dorsal-drivers`.

use glam::Vec3;

/// Decompresses LZF data into `out_len` bytes.
pub fn lzf_decompress(input: &[u8], out_len: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(out_len);
    let mut ip = 0usize;
    while ip < input.len() {
        let ctrl = usize::from(input[ip]);
        ip += 1;
        if ctrl < 32 {
            let run = ctrl + 1;
            let lit = input.get(ip..ip + run).ok_or("lzf: literal run past the end")?;
            out.extend_from_slice(lit);
            ip += run;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += usize::from(*input.get(ip).ok_or("lzf: truncated length")?);
                ip += 1;
            }
            let low = usize::from(*input.get(ip).ok_or("lzf: truncated offset")?);
            ip += 1;
            let back = ((ctrl & 0x1f) << 8) + low + 1;
            let start = out.len().checked_sub(back).ok_or("lzf: reference before the start")?;
            for k in 0..len + 2 {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    if out.len() != out_len {
        return Err(format!("lzf: {} bytes, header says {out_len}", out.len()));
    }
    Ok(out)
}

/// The points of a PCD file (NaN where the sensor saw nothing).
pub fn read_pcd_xyz(bytes: &[u8]) -> Result<Vec<Vec3>, String> {
    let mut pos = 0usize;
    let mut fields: Vec<String> = Vec::new();
    let mut sizes: Vec<usize> = Vec::new();
    let mut points = 0usize;
    let data_kind;
    loop {
        let end = bytes[pos..].iter().position(|&b| b == b'\n').ok_or("pcd: header without DATA")? + pos;
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|e| format!("pcd header: {e}"))?.trim().to_string();
        pos = end + 1;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("FIELDS") => fields = words.map(str::to_string).collect(),
            Some("SIZE") => sizes = words.map(|w| w.parse().unwrap_or(0)).collect(),
            Some("POINTS") => points = words.next().and_then(|w| w.parse().ok()).ok_or("pcd: bad POINTS")?,
            Some("DATA") => {
                data_kind = words.next().ok_or("pcd: DATA without kind")?.to_string();
                break;
            }
            _ => {}
        }
    }
    if sizes.len() != fields.len() || sizes.iter().any(|&s| s != 4) {
        return Err(format!("pcd: only 4-byte fields supported, got {sizes:?}"));
    }
    let stride = 4 * fields.len();
    let idx = |name: &str| fields.iter().position(|f| f == name).ok_or(format!("pcd: no field {name}"));
    let (ix, iy, iz) = (idx("x")?, idx("y")?, idx("z")?);
    let f32_at = |buf: &[u8], off: usize| f32::from_le_bytes([buf[off], buf[off + 1], buf[off + 2], buf[off + 3]]);
    match data_kind.as_str() {
        "binary" => {
            let body = bytes.get(pos..pos + points * stride).ok_or("pcd: binary body too short")?;
            Ok((0..points)
                .map(|i| {
                    let o = i * stride;
                    Vec3::new(f32_at(body, o + 4 * ix), f32_at(body, o + 4 * iy), f32_at(body, o + 4 * iz))
                })
                .collect())
        }
        "binary_compressed" => {
            let head = bytes.get(pos..pos + 8).ok_or("pcd: no compressed sizes")?;
            let csize = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
            let usize_ = u32::from_le_bytes([head[4], head[5], head[6], head[7]]) as usize;
            let body = bytes.get(pos + 8..pos + 8 + csize).ok_or("pcd: compressed body too short")?;
            let raw = lzf_decompress(body, usize_)?;
            if raw.len() < points * stride {
                return Err("pcd: decompressed body too short".into());
            }
            // Field-major: all x, then all y, ...
            let col = |f: usize, i: usize| f32_at(&raw, 4 * (f * points + i));
            Ok((0..points).map(|i| Vec3::new(col(ix, i), col(iy, i), col(iz, i))).collect())
        }
        other => Err(format!("pcd: DATA {other} not supported")),
    }
}
