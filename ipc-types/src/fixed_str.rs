//! A fixed-capacity UTF-8 string that can live inside a `#[repr(C)]` shared-memory message.

use iceoryx2::prelude::ZeroCopySend;

/// Up to `N` bytes of UTF-8 text with an explicit length, no heap and no terminator.
///
/// Layout: `len: u32` (bytes in use) followed by `bytes: [u8; N]`; bytes past `len` are zero.
/// Text longer than `N` bytes is cut at the last character boundary that fits, so the stored
/// bytes are always valid UTF-8 when written through [`FixedStr::new`].
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct FixedStr<const N: usize> {
    len: u32,
    bytes: [u8; N],
}

impl<const N: usize> FixedStr<N> {
    /// Stores `text`, truncated at a character boundary to at most `N` bytes.
    pub fn new(text: &str) -> Self {
        let mut end = text.len().min(N);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; N];
        bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        Self {
            // `end <= N`, and every N used in this crate is far below u32::MAX.
            len: end as u32,
            bytes,
        }
    }

    /// The text, or `None` when the length is out of range or the bytes are not UTF-8 (a
    /// message written by a foreign or faulty publisher).
    pub fn as_str(&self) -> Option<&str> {
        let len = usize::try_from(self.len).ok()?;
        std::str::from_utf8(self.bytes.get(..len)?).ok()
    }

    /// The text, with invalid content replaced by an empty string.
    pub fn to_string_lossy(&self) -> String {
        self.as_str().unwrap_or_default().to_owned()
    }

    /// Capacity in bytes.
    pub const fn capacity() -> usize {
        N
    }
}

impl<const N: usize> Default for FixedStr<N> {
    fn default() -> Self {
        Self {
            len: 0,
            bytes: [0u8; N],
        }
    }
}

impl<const N: usize> std::fmt::Debug for FixedStr<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.as_str() {
            Some(s) => write!(f, "{s:?}"),
            None => write!(f, "<invalid utf-8, len {}>", self.len),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_short_text() {
        let s = FixedStr::<16>::new("α ok");
        assert_eq!(s.as_str(), Some("α ok"));
    }

    #[test]
    fn truncates_at_a_char_boundary() {
        // "ααα" is 6 bytes; 5 bytes of capacity keep two whole characters.
        let s = FixedStr::<5>::new("ααα");
        assert_eq!(s.as_str(), Some("αα"));
    }

    #[test]
    fn rejects_corrupt_length_and_bytes() {
        let mut s = FixedStr::<4>::new("ab");
        s.len = 9;
        assert_eq!(s.as_str(), None);
        s.len = 2;
        s.bytes[0] = 0xff;
        assert_eq!(s.as_str(), None);
        assert_eq!(s.to_string_lossy(), "");
    }
}
