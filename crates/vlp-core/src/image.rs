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

    /// The image turned counter-clockwise by `quarter_turns` quarter
    /// turns (taken modulo 4): how a frame stored turned clockwise from the
    /// sensor's readout is turned back, so that its rows are the sensor's.
    pub fn turned_counter_clockwise(&self, quarter_turns: u8) -> Self {
        let (w, h) = (self.width as usize, self.height as usize);
        let at = |x: usize, y: usize| self.data[y * w + x];
        match quarter_turns % 4 {
            0 => self.clone(),
            2 => Self {
                width: self.width,
                height: self.height,
                data: self.data.iter().rev().copied().collect(),
            },
            // Out (x, y) of an h-wide, w-tall image: in (w-1-y, x) for one
            // turn, (y, h-1-x) for three.
            q => Self {
                width: self.height,
                height: self.width,
                data: (0..w)
                    .flat_map(|y| (0..h).map(move |x| (x, y)))
                    .map(|(x, y)| if q == 1 { at(w - 1 - y, x) } else { at(y, h - 1 - x) })
                    .collect(),
            },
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
    /// The frame turned counter-clockwise by `quarter_turns` quarter turns
    /// ([`Image::turned_counter_clockwise`]).
    pub fn turned_counter_clockwise(&self, quarter_turns: u8) -> Self {
        match self {
            Frame::Gray8(i) => Frame::Gray8(i.turned_counter_clockwise(quarter_turns)),
            Frame::Gray16(i) => Frame::Gray16(i.turned_counter_clockwise(quarter_turns)),
        }
    }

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
    fn quarter_turns_move_each_pixel_where_a_turn_takes_it() {
        // 3 wide, 2 tall:  a b c / d e f.
        let img = Image::from_vec(3, 2, vec![1u8, 2, 3, 4, 5, 6]).unwrap();
        let one = img.turned_counter_clockwise(1);
        assert_eq!((one.width(), one.height()), (2, 3));
        // Counter-clockwise: the right column becomes the top row.
        assert_eq!(one.as_slice(), &[3, 6, 2, 5, 1, 4]);
        assert_eq!(img.turned_counter_clockwise(2).as_slice(), &[6, 5, 4, 3, 2, 1]);
        let three = img.turned_counter_clockwise(3);
        assert_eq!(three.as_slice(), &[4, 1, 5, 2, 6, 3]);
        // Four turns, or one and three, are none.
        assert_eq!(one.turned_counter_clockwise(3), img);
        assert_eq!(img.turned_counter_clockwise(4), img);
    }

    #[test]
    fn sixteen_bit_samples_narrow_saturating() {
        let img = Gray16::from_vec(5, 1, vec![0, 200, 255, 300, u16::MAX]).unwrap();
        let n = img.to_gray8_saturating();
        assert_eq!((n.width(), n.height()), (5, 1));
        assert_eq!(n.as_slice(), &[0, 200, 255, 255, 255]);
    }
}
