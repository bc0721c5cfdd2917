//! RGB images and their files: PNG bytes in datasets, PNG and GIF files on disk (written
//! atomically: a temporary name, then a rename).

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::CoreError;

/// An RGB image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; (width * height * 3) as usize],
        }
    }

    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

/// Encodes an RGB frame as a PNG file.
pub fn encode_png(image: &Image) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, image.width, image.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        w.write_image_data(&image.data).map_err(|e| e.to_string())?;
        w.finish().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// Decodes a PNG file (8-bit RGB, RGBA, grey or grey+alpha, or palette) to RGB.
pub fn decode_png(bytes: &[u8]) -> Result<Image, String> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| e.to_string())?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("PNG too large")?];
    let frame = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
    let (w, h) = (frame.width, frame.height);
    let data = &buf[..frame.buffer_size()];
    let rgb: Vec<u8> = match frame.color_type {
        png::ColorType::Rgb => data.to_vec(),
        png::ColorType::Rgba => data
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        png::ColorType::Grayscale => data.iter().flat_map(|g| [*g, *g, *g]).collect(),
        png::ColorType::GrayscaleAlpha => data
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0]])
            .collect(),
        png::ColorType::Indexed => return Err("palette PNG was not expanded".into()),
    };
    Ok(Image {
        width: w,
        height: h,
        data: rgb,
    })
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> CoreError + '_ {
    move |source| CoreError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn encode_err(path: &Path, e: impl std::fmt::Display) -> CoreError {
    CoreError::Encode {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Writes to `path.tmp` with `write`, then renames over `path`, so a crash never leaves a
/// truncated file under the final name.
fn write_atomic(
    path: &Path,
    write: impl FnOnce(BufWriter<File>) -> Result<(), CoreError>,
) -> Result<(), CoreError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let file = File::create(&tmp).map_err(io_err(&tmp))?;
    write(BufWriter::new(file))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Saves an RGB image as PNG.
pub fn write_png(path: &Path, image: &Image) -> Result<(), CoreError> {
    write_atomic(path, |w| {
        let mut encoder = png::Encoder::new(w, image.width, image.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| encode_err(path, e))?;
        writer
            .write_image_data(&image.data)
            .map_err(|e| encode_err(path, e))?;
        writer.finish().map_err(|e| encode_err(path, e))
    })
}

/// Saves frames as a looping GIF, `delay_cs` hundredths of a second per frame.
pub fn write_gif(path: &Path, frames: &[Image], delay_cs: u16) -> Result<(), CoreError> {
    let Some(first) = frames.first() else {
        return Err(encode_err(path, "no frames"));
    };
    let (w, h) = (first.width, first.height);
    if frames.iter().any(|f| f.width != w || f.height != h) {
        return Err(encode_err(path, "frames differ in size"));
    }
    let (w16, h16) = (
        u16::try_from(w).map_err(|e| encode_err(path, e))?,
        u16::try_from(h).map_err(|e| encode_err(path, e))?,
    );
    write_atomic(path, |out| {
        let mut encoder = gif::Encoder::new(out, w16, h16, &[]).map_err(|e| encode_err(path, e))?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| encode_err(path, e))?;
        for f in frames {
            let mut frame = gif::Frame::from_rgb_speed(w16, h16, &f.data, 10);
            frame.delay = delay_cs;
            encoder
                .write_frame(&frame)
                .map_err(|e| encode_err(path, e))?;
        }
        Ok(())
    })
}

/// Places images side by side (top-aligned) on a white strip, with `gap` pixels between.
pub fn hstack(images: &[&Image], gap: u32) -> Image {
    let width =
        images.iter().map(|i| i.width).sum::<u32>() + gap * images.len().saturating_sub(1) as u32;
    let height = images.iter().map(|i| i.height).max().unwrap_or(0);
    let mut out = Image::new(width, height);
    out.data.fill(255);
    let mut x0 = 0;
    for img in images {
        for y in 0..img.height {
            let src = (y * img.width * 3) as usize;
            let dst = ((y * width + x0) * 3) as usize;
            out.data[dst..dst + (img.width * 3) as usize]
                .copy_from_slice(&img.data[src..src + (img.width * 3) as usize]);
        }
        x0 += img.width + gap;
    }
    out
}

/// Nearest-neighbour upscaling by an integer factor (for figures people look at).
pub fn upscale(image: &Image, factor: u32) -> Image {
    let mut out = Image::new(image.width * factor, image.height * factor);
    for y in 0..out.height {
        for x in 0..out.width {
            let p = image.pixel(x / factor, y / factor);
            let i = ((y * out.width + x) * 3) as usize;
            out.data[i..i + 3].copy_from_slice(&p);
        }
    }
    out
}

/// `image` fitted to `[height, width]`: its aspect kept by a centre crop or by black padding
/// (`fit`), then resampled by area averaging (each output pixel the mean of the source area
/// it covers, as OpenCV's `INTER_AREA` when shrinking; bilinear-like when growing). An image
/// of the target size is returned as it is.
pub fn fit_to(image: &Image, [height, width]: [usize; 2], fit: crate::CameraFit) -> Image {
    let (w, h) = (image.width as usize, image.height as usize);
    if (h, w) == (height, width) || w == 0 || h == 0 || width == 0 || height == 0 {
        return image.clone();
    }
    // The source window (x0, y0, cw, ch) with the target's aspect, possibly outside the image.
    let (cw, ch) = match fit {
        crate::CameraFit::Crop => {
            if w * height > h * width {
                (h as f64 * width as f64 / height as f64, h as f64)
            } else {
                (w as f64, w as f64 * height as f64 / width as f64)
            }
        }
        crate::CameraFit::Pad => {
            if w * height > h * width {
                (w as f64, w as f64 * height as f64 / width as f64)
            } else {
                (h as f64 * width as f64 / height as f64, h as f64)
            }
        }
    };
    let (x0, y0) = ((w as f64 - cw) / 2.0, (h as f64 - ch) / 2.0);
    let xs = spans(x0, cw, width, w);
    let ys = spans(y0, ch, height, h);
    let mut out = Image::new(width as u32, height as u32);
    for (oy, yspan) in ys.iter().enumerate() {
        for (ox, xspan) in xs.iter().enumerate() {
            let mut acc = [0f64; 3];
            let mut total = 0f64;
            for &(sy, wy) in yspan {
                for &(sx, wx) in xspan {
                    let wgt = wy * wx;
                    total += wgt;
                    if let (Some(sx), Some(sy)) = (sx, sy) {
                        let i = (sy * w + sx) * 3;
                        for (a, &v) in acc.iter_mut().zip(&image.data[i..i + 3]) {
                            *a += wgt * v as f64;
                        }
                    }
                }
            }
            let o = (oy * width + ox) * 3;
            for (px, a) in out.data[o..o + 3].iter_mut().zip(acc) {
                *px = (a / total.max(1e-12)).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}

/// Per output pixel along one axis, the source pixels it covers and their weights; `None`
/// for a pixel outside the image (padding, black). A footprint under one pixel wide (an
/// enlargement) is widened to one pixel centred on it, which interpolates linearly.
fn spans(start: f64, len: f64, out: usize, src: usize) -> Vec<Vec<(Option<usize>, f64)>> {
    let step = len / out as f64;
    (0..out)
        .map(|o| {
            let centre = start + (o as f64 + 0.5) * step;
            let half = step.max(1.0) / 2.0;
            let (a, b) = (centre - half, centre + half);
            let mut v = Vec::new();
            let mut p = a.floor();
            while p < b {
                let overlap = (b.min(p + 1.0) - a.max(p)).max(0.0);
                if overlap > 0.0 {
                    let inside = p >= 0.0 && (p as usize) < src;
                    // Enlarging, edge pixels repeat rather than fade into black; padding
                    // (shrinking or not) stays black.
                    let idx = if inside {
                        Some(p as usize)
                    } else if step < 1.0 && p >= -1.0 && p <= src as f64 {
                        Some((p.max(0.0) as usize).min(src - 1))
                    } else {
                        None
                    };
                    v.push((idx, overlap));
                }
                p += 1.0;
            }
            v
        })
        .collect()
}

#[cfg(test)]
mod fit_tests {
    use super::*;
    use crate::CameraFit;

    fn gradient(w: u32, h: u32) -> Image {
        let mut img = Image::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                img.data[i] = (x * 255 / (w - 1)) as u8;
                img.data[i + 1] = (y * 255 / (h - 1)) as u8;
                img.data[i + 2] = 100;
            }
        }
        img
    }

    #[test]
    fn area_shrink_averages_blocks() {
        // 4×4 of 2×2 blocks with known means → 2×2.
        let mut img = Image::new(4, 4);
        for (i, px) in img.data.chunks_mut(3).enumerate() {
            let (x, y) = (i % 4, i / 4);
            let v = ((x + y) % 2) as u8 * 200;
            px.copy_from_slice(&[v, v, v]);
        }
        let out = fit_to(&img, [2, 2], CameraFit::Crop);
        assert!(out.data.iter().all(|&v| v == 100), "{:?}", out.data);
    }

    #[test]
    fn crop_keeps_the_centre_and_pad_adds_black_bars() {
        let img = gradient(8, 4);
        let crop = fit_to(&img, [4, 4], CameraFit::Crop);
        // The centre four columns of a horizontal ramp: x = 2..6 of 0..7.
        assert_eq!(crop.pixel(0, 0)[0], img.pixel(2, 0)[0]);
        assert_eq!(crop.pixel(3, 3)[0], img.pixel(5, 3)[0]);
        let pad = fit_to(&img, [4, 4], CameraFit::Pad);
        assert_eq!(pad.pixel(0, 0), [0, 0, 0]);
        assert_eq!(pad.pixel(3, 3), [0, 0, 0]);
        assert_ne!(pad.pixel(1, 1), [0, 0, 0]);
        // Growing keeps the range of a ramp and its ends.
        let big = fit_to(&gradient(4, 4), [8, 8], CameraFit::Crop);
        assert_eq!(big.pixel(0, 0)[0], 0);
        assert_eq!(big.pixel(7, 7)[0], 255);
        assert_eq!((big.width, big.height), (8, 8));
    }
}
