//! Format detection needs the first bytes before any decoder reads them, and a `BufRead` only
//! promises what one `fill_buf` returns: take them out, then serve them again first.

use std::io::{self, BufRead, ErrorKind, Read};

/// An input with its first bytes already taken out for format detection, served again first.
pub(crate) struct Peeked<R> {
    pub head: Vec<u8>,
    pos: usize,
    inner: R,
}

impl<R: BufRead> Peeked<R> {
    /// Take up to `n` bytes from the front of `inner` (fewer only if it ends).
    pub fn new(mut inner: R, n: usize) -> io::Result<Self> {
        let mut head = Vec::with_capacity(n);
        while head.len() < n {
            let available = match inner.fill_buf() {
                Ok(bytes) => bytes,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if available.is_empty() {
                break;
            }
            let take = available.len().min(n - head.len());
            head.extend_from_slice(&available[..take]);
            inner.consume(take);
        }
        Ok(Self {
            head,
            pos: 0,
            inner,
        })
    }
}

impl<R: BufRead> Read for Peeked<R> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        let available = self.fill_buf()?;
        let n = available.len().min(out.len());
        out[..n].copy_from_slice(&available[..n]);
        self.consume(n);
        Ok(n)
    }
}

impl<R: BufRead> BufRead for Peeked<R> {
    fn fill_buf(&mut self) -> io::Result<&[u8]> {
        if self.pos < self.head.len() {
            Ok(&self.head[self.pos..])
        } else {
            self.inner.fill_buf()
        }
    }
    fn consume(&mut self, amount: usize) {
        let from_head = (self.head.len() - self.pos).min(amount);
        self.pos += from_head;
        self.inner.consume(amount - from_head);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serves_its_head_then_the_rest() {
        let mut p = Peeked::new(&b"hello world"[..], 4).unwrap();
        let mut out = String::new();
        p.read_to_string(&mut out).unwrap();
        assert_eq!(out, "hello world");
    }
}
