//! PNG and GIF output for camera images, written atomically (temporary name, then rename).

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::SimError;
use crate::render::Image;

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn encode_err(path: &Path, e: impl std::fmt::Display) -> SimError {
    SimError::Encode {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Writes to `path.tmp` with `write`, then renames over `path`, so a crash never leaves a
/// truncated file under the final name.
fn write_atomic(
    path: &Path,
    write: impl FnOnce(BufWriter<File>) -> Result<(), SimError>,
) -> Result<(), SimError> {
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
pub fn write_png(path: &Path, image: &Image) -> Result<(), SimError> {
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
pub fn write_gif(path: &Path, frames: &[Image], delay_cs: u16) -> Result<(), SimError> {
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
