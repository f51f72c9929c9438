//! Memory estimates before allocating, and fallible allocation: a request whose buffers would not fit is refused
//! up front with its estimate ([`Error::Memory`]) instead of aborting on a failed allocation.

use crate::error::{Error, Result};

/// Refuse `what` if its estimated `bytes` exceed `limit`.
pub fn check(what: &str, bytes: u64, limit: u64) -> Result<()> {
    if bytes > limit {
        return Err(Error::Memory { what: what.to_string(), bytes, limit });
    }
    Ok(())
}

/// The bytes of `n` values of `T`, saturating (an estimate, never an overflow).
pub fn bytes_of<T>(n: u64) -> u64 {
    n.saturating_mul(std::mem::size_of::<T>() as u64)
}

/// A vector of `n` copies of `value`, its memory asked for fallibly: a failed allocation is
/// [`Error::Allocation`] naming `what`, not an abort.
pub fn try_filled<T: Clone>(n: usize, value: T, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| Error::Allocation { what: what.to_string(), bytes: bytes_of::<T>(n as u64) })?;
    v.resize(n, value);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_beyond_the_limit_and_failed_allocations_are_errors() {
        let e = check("render", 30_000_000_000, 4_000_000_000).unwrap_err().to_string();
        assert!(e.starts_with("render: needs about 30.00 GB of memory, more than the limit of 4.00 GB"), "{e}");
        assert!(check("render", 1, 2).is_ok());
        assert_eq!(bytes_of::<f64>(u64::MAX), u64::MAX);
        assert_eq!(try_filled(3, 7u8, "x").unwrap(), vec![7, 7, 7]);
        let e = try_filled(usize::MAX / 2, 0u64, "the frame").unwrap_err().to_string();
        assert!(e.starts_with("the frame: could not allocate"), "{e}");
    }
}
