//! 16-bit depth PNGs (the TUM RGB-D / OpenNI convention: one grey channel, u16 millimetres,
//! 0 = no return).

use anyhow::{bail, Context, Result};

/// A depth image read from a PNG.
#[derive(Debug)]
pub struct DepthImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Depth values, row-major.
    pub data: Vec<u16>,
}

/// Reads a 16-bit single-channel PNG; anything else (8-bit, RGB, palette…) is refused.
pub fn read(path: &std::path::Path) -> Result<DepthImage> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    decode(std::io::BufReader::new(file)).with_context(|| format!("in {}", path.display()))
}

/// Decodes a 16-bit grey PNG from a reader.
pub fn decode(r: impl std::io::Read) -> Result<DepthImage> {
    let mut dec = png::Decoder::new(r);
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().context("not a PNG image")?;
    let info = reader.info();
    let (w, h) = (info.width, info.height);
    if info.color_type != png::ColorType::Grayscale {
        bail!(
            "depth PNG: must be one grey channel, not {:?}",
            info.color_type
        );
    }
    if info.bit_depth != png::BitDepth::Sixteen {
        bail!(
            "depth PNG: must be 16 bits per pixel, not {:?} (an 8-bit image holds no millimetres)",
            info.bit_depth
        );
    }
    if (w as u64) * (h as u64) > 64 * 1024 * 1024 {
        bail!("depth PNG: {w} × {h} is larger than any depth camera");
    }
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let frame = reader
        .next_frame(&mut buf)
        .context("depth PNG: corrupt image data")?;
    let bytes = &buf[..frame.buffer_size()];
    let data = bytes
        .chunks_exact(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect();
    Ok(DepthImage {
        width: w,
        height: h,
        data,
    })
}

/// Writes a 16-bit grey PNG.
pub fn write(path: &std::path::Path, width: u32, height: u32, data: &[u16]) -> Result<()> {
    let img: image::ImageBuffer<image::Luma<u16>, Vec<u16>> =
        image::ImageBuffer::from_raw(width, height, data.to_vec())
            .context("depth image size does not match its data")?;
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("gpmp-depth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("d.png");
        let data: Vec<u16> = (0..12).map(|i| i * 1000).collect();
        write(&p, 4, 3, &data).unwrap();
        let back = read(&p).unwrap();
        assert_eq!((back.width, back.height), (4, 3));
        assert_eq!(back.data, data);
        let p8 = dir.join("8.png");
        image::GrayImage::new(4, 3).save(&p8).unwrap();
        assert!(format!("{:#}", read(&p8).unwrap_err()).contains("16 bits"));
        let rgb = dir.join("rgb.png");
        image::RgbImage::new(4, 3).save(&rgb).unwrap();
        assert!(format!("{:#}", read(&rgb).unwrap_err()).contains("grey"));
        std::fs::write(dir.join("junk.png"), b"not a png").unwrap();
        assert!(read(&dir.join("junk.png")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
