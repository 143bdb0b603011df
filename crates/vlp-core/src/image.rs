//! Typed grayscale image buffers shared by every crate.
//!
//! Conventions: row-major, `data[row * width + col]`; pixel (u, v) =
//! (column, row) as in the contract.

/// A grayscale image of `T` samples (`u8` or `u16`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image<T> {
    width: u32,
    height: u32,
    data: Vec<T>,
}

/// An 8-bit frame.
pub type Gray8 = Image<u8>;
/// A 16-bit frame.
pub type Gray16 = Image<u16>;

/// The buffer does not have `width * height` samples.
#[derive(Debug, Clone, thiserror::Error)]
#[error("image buffer has {len} samples, {width}x{height} needs {needed}")]
pub struct SizeError {
    /// Width asked for.
    pub width: u32,
    /// Height asked for.
    pub height: u32,
    /// Samples given.
    pub len: usize,
    /// Samples needed.
    pub needed: usize,
}

impl<T: Copy + Default> Image<T> {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![T::default(); width as usize * height as usize],
        }
    }

    /// Wraps a row-major buffer.
    pub fn from_vec(width: u32, height: u32, data: Vec<T>) -> Result<Self, SizeError> {
        let needed = width as usize * height as usize;
        if data.len() != needed {
            return Err(SizeError {
                width,
                height,
                len: data.len(),
                needed,
            });
        }
        Ok(Self { width, height, data })
    }

    /// Columns.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// All samples, row-major.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// All samples, row-major, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// The buffer.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// One row; `None` past the last.
    pub fn row(&self, r: u32) -> Option<&[T]> {
        if r >= self.height {
            return None;
        }
        let w = self.width as usize;
        let start = r as usize * w;
        self.data.get(start..start + w)
    }

    /// The sample at (column, row); `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<T> {
        if u >= self.width || v >= self.height {
            return None;
        }
        self.data.get(v as usize * self.width as usize + u as usize).copied()
    }
}

/// A frame of either bit depth, as decoded from a file or a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Frame {
    /// 8 bits per sample.
    Gray8(Gray8),
    /// 16 bits per sample.
    Gray16(Gray16),
}

impl Gray16 {
    /// The samples narrowed to 8 bits, saturating at 255: the frame an
    /// 8-bit sensor delivers from a rendering quantised to its depth.
    pub fn to_gray8_saturating(&self) -> Gray8 {
        Image {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|&v| v.min(255) as u8).collect(),
        }
    }
}

impl Frame {
    /// Columns.
    pub fn width(&self) -> u32 {
        match self {
            Frame::Gray8(i) => i.width(),
            Frame::Gray16(i) => i.width(),
        }
    }
    /// Rows.
    pub fn height(&self) -> u32 {
        match self {
            Frame::Gray8(i) => i.height(),
            Frame::Gray16(i) => i.height(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sixteen_bit_samples_narrow_saturating() {
        let img = Gray16::from_vec(5, 1, vec![0, 200, 255, 300, u16::MAX]).unwrap();
        let n = img.to_gray8_saturating();
        assert_eq!((n.width(), n.height()), (5, 1));
        assert_eq!(n.as_slice(), &[0, 200, 255, 255, 255]);
    }
}
