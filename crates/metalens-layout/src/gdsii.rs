//! A streaming GDSII (Calma stream format, release 6) writer: records go straight to a [`Write`], so a flat
//! layout of millions of polygons is written in bounded memory. Only what a pillar layout needs is written:
//! structures, boundaries, structure and array references.
//!
//! A record is a big-endian `u16` length (header included), a record type and a data type, then its data,
//! padded to an even length. Reals are the format's 8-byte excess-64 base-16 floats. The reference is the
//! format's description in the GDSII Stream Format Manual (Calma, release 6.0, 1987), as gdstk and KLayout
//! read it.

use std::io::{self, Write};

const HEADER: u16 = 0x0002;
const BGNLIB: u16 = 0x0102;
const LIBNAME: u16 = 0x0206;
const UNITS: u16 = 0x0305;
const ENDLIB: u16 = 0x0400;
const BGNSTR: u16 = 0x0502;
const STRNAME: u16 = 0x0606;
const ENDSTR: u16 = 0x0700;
const BOUNDARY: u16 = 0x0800;
const SREF: u16 = 0x0A00;
const AREF: u16 = 0x0B00;
const LAYER: u16 = 0x0D02;
const DATATYPE: u16 = 0x0E02;
const XY: u16 = 0x1003;
const ENDEL: u16 = 0x1100;
const SNAME: u16 = 0x1206;
const COLROW: u16 = 0x1302;

/// The largest column or row count of one array reference.
pub const MAX_COLROW: u32 = 32767;

/// The most vertices of one boundary (the format's 8191 points, the closing one included).
pub const MAX_VERTICES: usize = 8190;

/// A GDSII 8-byte real: sign, 7-bit excess-64 exponent of 16, 56-bit mantissa (`m / 2^56 * 16^(e - 64)`).
pub fn real8(v: f64) -> [u8; 8] {
    if v == 0.0 || !v.is_finite() {
        return [0; 8];
    }
    let sign = if v < 0.0 { 0x80u8 } else { 0 };
    let mut m = v.abs();
    let mut e: i32 = 64;
    while m >= 1.0 {
        m /= 16.0;
        e += 1;
    }
    while m < 1.0 / 16.0 {
        m *= 16.0;
        e -= 1;
    }
    let mant = (m * (1u64 << 56) as f64).round() as u64;
    // Rounding up to 2^56 carries into the exponent.
    let (mant, e) = if mant >> 56 != 0 { (mant >> 4, e + 1) } else { (mant, e) };
    let mut out = mant.to_be_bytes();
    out[0] = sign | (e.clamp(0, 127) as u8);
    out
}

/// The value of a GDSII 8-byte real (the inverse of [`real8`]).
pub fn from_real8(b: [u8; 8]) -> f64 {
    let sign = if b[0] & 0x80 != 0 { -1.0 } else { 1.0 };
    let e = (b[0] & 0x7f) as i32 - 64;
    let mut m = [0u8; 8];
    m[1..].copy_from_slice(&b[1..]);
    sign * u64::from_be_bytes(m) as f64 / (1u64 << 56) as f64 * 16f64.powi(e)
}

/// A GDSII stream being written.
pub struct Writer<W: Write> {
    out: W,
    buf: Vec<u8>,
}

impl<W: Write> Writer<W> {
    /// Begin a library `name` whose database unit is `db_unit` metres and whose user unit is 1 um. The
    /// modification and access times are fixed (1970-01-01), so that one design always gives the same bytes.
    pub fn new(out: W, name: &str, db_unit: f64) -> io::Result<Self> {
        let mut w = Writer { out, buf: Vec::with_capacity(1 << 16) };
        w.record(HEADER, &600i16.to_be_bytes())?;
        w.record(BGNLIB, &timestamps())?;
        w.string(LIBNAME, name)?;
        let mut units = [0u8; 16];
        units[..8].copy_from_slice(&real8(db_unit / 1e-6));
        units[8..].copy_from_slice(&real8(db_unit));
        w.record(UNITS, &units)?;
        Ok(w)
    }

    fn record(&mut self, kind: u16, data: &[u8]) -> io::Result<()> {
        let len = 4 + data.len() + data.len() % 2;
        let len = u16::try_from(len).map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "a GDSII record longer than 65534 bytes"))?;
        self.out.write_all(&len.to_be_bytes())?;
        self.out.write_all(&kind.to_be_bytes())?;
        self.out.write_all(data)?;
        if data.len() % 2 == 1 {
            self.out.write_all(&[0])?;
        }
        Ok(())
    }

    fn string(&mut self, kind: u16, s: &str) -> io::Result<()> {
        self.record(kind, s.as_bytes())
    }

    fn xy(&mut self, points: &[(i32, i32)]) -> io::Result<()> {
        self.buf.clear();
        for &(x, y) in points {
            self.buf.extend_from_slice(&x.to_be_bytes());
            self.buf.extend_from_slice(&y.to_be_bytes());
        }
        let data = std::mem::take(&mut self.buf);
        let r = self.record(XY, &data);
        self.buf = data;
        r
    }

    /// Begin structure (cell) `name`.
    pub fn begin_structure(&mut self, name: &str) -> io::Result<()> {
        self.record(BGNSTR, &timestamps())?;
        self.string(STRNAME, name)
    }

    /// End the current structure.
    pub fn end_structure(&mut self) -> io::Result<()> {
        self.record(ENDSTR, &[])
    }

    /// A polygon on `(layer, datatype)`, its vertices in database units (not closed: the closing vertex is
    /// added).
    pub fn boundary(&mut self, layer: i16, datatype: i16, vertices: &[(i32, i32)]) -> io::Result<()> {
        self.record(BOUNDARY, &[])?;
        self.record(LAYER, &layer.to_be_bytes())?;
        self.record(DATATYPE, &datatype.to_be_bytes())?;
        let mut closed = Vec::with_capacity(vertices.len() + 1);
        closed.extend_from_slice(vertices);
        closed.push(vertices[0]);
        self.xy(&closed)?;
        self.record(ENDEL, &[])
    }

    /// A reference to structure `name` placed at `at`.
    pub fn sref(&mut self, name: &str, at: (i32, i32)) -> io::Result<()> {
        self.record(SREF, &[])?;
        self.string(SNAME, name)?;
        self.xy(&[at])?;
        self.record(ENDEL, &[])
    }

    /// A `cols x rows` array of structure `name`, the first at `origin`, spaced `(dx, 0)` along a row and
    /// `(0, dy)` between rows (at most [`MAX_COLROW`] each).
    pub fn aref(&mut self, name: &str, origin: (i32, i32), cols: u32, rows: u32, dx: i32, dy: i32) -> io::Result<()> {
        if cols > MAX_COLROW || rows > MAX_COLROW {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "a GDSII array of more than 32767 columns or rows"));
        }
        self.record(AREF, &[])?;
        self.string(SNAME, name)?;
        let mut cr = [0u8; 4];
        cr[..2].copy_from_slice(&(cols as i16).to_be_bytes());
        cr[2..].copy_from_slice(&(rows as i16).to_be_bytes());
        self.record(COLROW, &cr)?;
        let (x, y) = origin;
        let far = |o: i32, n: u32, d: i32| {
            i32::try_from(o as i64 + n as i64 * d as i64)
                .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "a GDSII array beyond 32-bit coordinates"))
        };
        self.xy(&[(x, y), (far(x, cols, dx)?, y), (x, far(y, rows, dy)?)])?;
        self.record(ENDEL, &[])
    }

    /// End the library and return the output.
    pub fn finish(mut self) -> io::Result<W> {
        self.record(ENDLIB, &[])?;
        self.out.flush()?;
        Ok(self.out)
    }

    /// The output, for writing bytes built elsewhere ([`boundary_bytes`]) between records.
    pub fn raw(&mut self) -> &mut W {
        &mut self.out
    }
}

/// The bytes of one boundary, as [`Writer::boundary`] writes it, appended to `out`: for building a flat
/// layout's rows in parallel and writing them in order.
pub fn boundary_bytes(out: &mut Vec<u8>, layer: i16, datatype: i16, vertices: &[(i32, i32)]) {
    out.extend_from_slice(&[0, 4, 0x08, 0x00, 0, 6, 0x0D, 0x02]);
    out.extend_from_slice(&layer.to_be_bytes());
    out.extend_from_slice(&[0, 6, 0x0E, 0x02]);
    out.extend_from_slice(&datatype.to_be_bytes());
    let len = (4 + 8 * (vertices.len() + 1)) as u16;
    out.extend_from_slice(&len.to_be_bytes());
    out.extend_from_slice(&XY.to_be_bytes());
    for &(x, y) in vertices.iter().chain(std::iter::once(&vertices[0])) {
        out.extend_from_slice(&x.to_be_bytes());
        out.extend_from_slice(&y.to_be_bytes());
    }
    out.extend_from_slice(&[0, 4, 0x11, 0x00]);
}

fn timestamps() -> [u8; 24] {
    let mut t = [0u8; 24];
    for half in 0..2 {
        for (k, v) in [70i16, 1, 1, 0, 0, 0].iter().enumerate() {
            t[half * 12 + 2 * k..half * 12 + 2 * k + 2].copy_from_slice(&v.to_be_bytes());
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reals_round_trip_and_match_the_formats_known_encodings() {
        // 1e-3 and 1e-9, the usual UNITS record, as every GDSII writer encodes them.
        assert_eq!(real8(1e-3)[..4], [0x3e, 0x41, 0x89, 0x37]);
        assert_eq!(real8(1e-9)[..4], [0x39, 0x44, 0xb8, 0x2f]);
        assert_eq!(real8(1.0), [0x41, 0x10, 0, 0, 0, 0, 0, 0]);
        for v in [1e-3, 1e-9, 0.5, -2.75, 123456.789, 1e-12] {
            assert!((from_real8(real8(v)) / v - 1.0).abs() < 1e-15, "{v}");
        }
    }

    #[test]
    fn a_boundary_written_by_the_writer_and_as_bytes_is_the_same() {
        let square = [(-10, -10), (10, -10), (10, 10), (-10, 10)];
        let mut w = Writer::new(Vec::new(), "T", 1e-9).unwrap();
        let start = w.raw().len();
        w.boundary(1, 0, &square).unwrap();
        let written = w.raw()[start..].to_vec();
        let mut built = Vec::new();
        boundary_bytes(&mut built, 1, 0, &square);
        assert_eq!(written, built);
        assert_eq!(built.len(), 4 + 6 + 6 + 4 + 5 * 8 + 4);
        let bytes = w.finish().unwrap();
        assert_eq!(&bytes[..6], &[0, 6, 0, 2, 2, 0x58], "HEADER 600");
        assert_eq!(&bytes[bytes.len() - 4..], &[0, 4, 4, 0], "ENDLIB");
    }
}
