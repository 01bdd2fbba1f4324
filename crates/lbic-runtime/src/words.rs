//! Plain-old-data encoding of slot values as a fixed number of 64-bit words.
//!
//! A value of a type implementing [`Words`] is written word by word into a slot's
//! atomic storage and read back the same way. The encoding is explicit (f64 as its
//! IEEE bits, integers two's complement, `bool` as 0/1, arrays element by element,
//! structs field by field in declaration order), so the layout is the same in every
//! process that maps the same region. Decoding never panics: any bit pattern decodes
//! to some value (a torn read is discarded by the seqlock before it is used).

use std::sync::atomic::{AtomicU64, Ordering};

/// Writes words sequentially into atomic storage (relaxed stores; the seqlock orders them).
pub struct WordWriter<'a> {
    words: &'a [AtomicU64],
    at: usize,
}

impl<'a> WordWriter<'a> {
    /// A writer at the start of `words`.
    pub fn new(words: &'a [AtomicU64]) -> Self {
        Self { words, at: 0 }
    }

    /// Stores one word (words past the end of the storage are dropped).
    #[inline]
    pub fn put(&mut self, w: u64) {
        if let Some(a) = self.words.get(self.at) {
            a.store(w, Ordering::Relaxed);
        }
        self.at += 1;
    }
}

/// Reads words sequentially from atomic storage (relaxed loads).
pub struct WordReader<'a> {
    words: &'a [AtomicU64],
    at: usize,
}

impl<'a> WordReader<'a> {
    /// A reader at the start of `words`.
    pub fn new(words: &'a [AtomicU64]) -> Self {
        Self { words, at: 0 }
    }

    /// Loads one word (0 past the end of the storage).
    #[inline]
    pub fn get(&mut self) -> u64 {
        let w = self
            .words
            .get(self.at)
            .map_or(0, |a| a.load(Ordering::Relaxed));
        self.at += 1;
        w
    }
}

/// A value with a fixed-size word encoding (see the module doc).
pub trait Words: Sized {
    /// Number of 64-bit words of the encoding.
    const WORDS: usize;
    /// Writes the encoding (exactly [`Self::WORDS`] words).
    fn encode(&self, w: &mut WordWriter<'_>);
    /// Reads a value from exactly [`Self::WORDS`] words; never panics.
    fn decode(r: &mut WordReader<'_>) -> Self;
}

impl Words for f64 {
    const WORDS: usize = 1;
    #[inline]
    fn encode(&self, w: &mut WordWriter<'_>) {
        w.put(self.to_bits());
    }
    #[inline]
    fn decode(r: &mut WordReader<'_>) -> Self {
        f64::from_bits(r.get())
    }
}

impl Words for u64 {
    const WORDS: usize = 1;
    #[inline]
    fn encode(&self, w: &mut WordWriter<'_>) {
        w.put(*self);
    }
    #[inline]
    fn decode(r: &mut WordReader<'_>) -> Self {
        r.get()
    }
}

impl Words for i64 {
    const WORDS: usize = 1;
    #[inline]
    fn encode(&self, w: &mut WordWriter<'_>) {
        w.put(*self as u64);
    }
    #[inline]
    fn decode(r: &mut WordReader<'_>) -> Self {
        r.get() as i64
    }
}

impl Words for u32 {
    const WORDS: usize = 1;
    #[inline]
    fn encode(&self, w: &mut WordWriter<'_>) {
        w.put(u64::from(*self));
    }
    #[inline]
    fn decode(r: &mut WordReader<'_>) -> Self {
        r.get() as u32
    }
}

impl Words for bool {
    const WORDS: usize = 1;
    #[inline]
    fn encode(&self, w: &mut WordWriter<'_>) {
        w.put(u64::from(*self));
    }
    #[inline]
    fn decode(r: &mut WordReader<'_>) -> Self {
        r.get() != 0
    }
}

impl<T: Words, const N: usize> Words for [T; N] {
    const WORDS: usize = N * T::WORDS;
    fn encode(&self, w: &mut WordWriter<'_>) {
        for v in self {
            v.encode(w);
        }
    }
    fn decode(r: &mut WordReader<'_>) -> Self {
        // `from_fn` calls the closure in index order.
        std::array::from_fn(|_| T::decode(r))
    }
}

/// Implements [`Words`] for a struct by listing its fields and their types in order.
#[macro_export]
macro_rules! impl_words {
    ($ty:ty { $($field:ident : $fty:ty),* $(,)? }) => {
        impl $crate::words::Words for $ty {
            const WORDS: usize = 0 $(+ <$fty as $crate::words::Words>::WORDS)*;
            fn encode(&self, w: &mut $crate::words::WordWriter<'_>) {
                $( <$fty as $crate::words::Words>::encode(&self.$field, w); )*
            }
            fn decode(r: &mut $crate::words::WordReader<'_>) -> Self {
                Self { $( $field: <$fty as $crate::words::Words>::decode(r), )* }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Clone, Copy)]
    struct Demo {
        a: f64,
        b: [i64; 2],
        c: bool,
    }
    impl_words!(Demo {
        a: f64,
        b: [i64; 2],
        c: bool
    });

    #[test]
    fn round_trip_preserves_bits() {
        let storage: Vec<AtomicU64> = (0..Demo::WORDS).map(|_| AtomicU64::new(0)).collect();
        assert_eq!(Demo::WORDS, 4);
        let v = Demo {
            a: -0.0,
            b: [-3, i64::MAX],
            c: true,
        };
        v.encode(&mut WordWriter::new(&storage));
        let back = Demo::decode(&mut WordReader::new(&storage));
        assert_eq!(back, v);
        assert!(back.a.is_sign_negative());
    }
}
