//! A minimal writer of level-5 MAT-files (MATLAB v5/v6/v7), written from MathWorks'
//! "MAT-File Format" (R2018b, ch. 1) for the tests: no MATLAB or scipy on the test machines, and
//! no binary fixtures without their generator. Shared by the ingest tests and the
//! process-boundary tests (`tests/cli_matfile.rs` includes this file by path).
//!
//! Layout: a 128-byte header (116 bytes of text, 8 of subsystem offset, version 0x0100, endian
//! indicator `IM`), then one data element per variable: an 8-byte tag (data type, byte count)
//! and a `miMATRIX` body of sub-elements (array flags, dimensions, name, data), each padded to
//! 8 bytes; names of at most 4 bytes use the small-element form, as MATLAB writes them. A
//! compressed variable (v7) is a `miCOMPRESSED` element holding the zlib stream of the whole
//! `miMATRIX` element, unpadded.
#![allow(dead_code)]

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_DOUBLE: u32 = 9;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

/// MATLAB array classes (Table 1-3).
pub const MX_CELL: u32 = 1;
pub const MX_STRUCT: u32 = 2;
pub const MX_CHAR: u32 = 4;
pub const MX_DOUBLE: u32 = 6;
pub const MX_UINT8: u32 = 9;
pub const MX_INT32: u32 = 12;

/// A zlib compressor.
pub type Zlib = fn(&[u8]) -> Vec<u8>;

/// A MAT-file under construction.
pub struct Mat5 {
    big: bool,
    compress: Option<Zlib>,
    elements: Vec<u8>,
    pub header_text: String,
    pub version: u16,
}

impl Default for Mat5 {
    fn default() -> Self {
        Self::new()
    }
}

impl Mat5 {
    /// A little-endian v6 file (uncompressed).
    pub fn new() -> Self {
        Mat5 {
            big: false,
            compress: None,
            elements: Vec::new(),
            header_text:
                "MATLAB 5.0 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024"
                    .into(),
            version: 0x0100,
        }
    }

    /// Big-endian (`MI`), as a SPARC MATLAB wrote.
    pub fn big_endian(mut self) -> Self {
        self.big = true;
        self
    }

    /// Compress the variables added from now on with `f` (a zlib compressor): v7.
    pub fn compressed(mut self, f: Zlib) -> Self {
        self.compress = Some(f);
        self
    }

    fn u32(&self, x: u32) -> [u8; 4] {
        if self.big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    }

    /// A normal sub-element: tag, data, zero padding to 8 bytes.
    fn sub(&self, ty: u32, data: &[u8], out: &mut Vec<u8>) {
        out.extend(self.u32(ty));
        out.extend(self.u32(data.len() as u32));
        out.extend(data);
        out.resize(out.len() + (8 - data.len() % 8) % 8, 0);
    }

    /// A small sub-element (at most 4 bytes of data in the tag's second word).
    fn small(&self, ty: u32, data: &[u8], out: &mut Vec<u8>) {
        assert!(data.len() <= 4);
        out.extend(self.u32(((data.len() as u32) << 16) | ty));
        let mut d = data.to_vec();
        d.resize(4, 0);
        out.extend(d);
    }

    /// The `miMATRIX` element of an array: flags, dims, name, then `body` (already encoded).
    fn matrix(&self, class: u32, flags: u32, dims: &[usize], name: &str, body: &[u8]) -> Vec<u8> {
        let mut m = Vec::new();
        let mut f = Vec::new();
        f.extend(self.u32(class | flags));
        f.extend(self.u32(0));
        self.sub(MI_UINT32, &f, &mut m);
        let d: Vec<u8> = dims.iter().flat_map(|x| self.u32(*x as u32)).collect();
        self.sub(MI_INT32, &d, &mut m);
        if name.len() <= 4 && !name.is_empty() {
            self.small(MI_INT8, name.as_bytes(), &mut m);
        } else {
            self.sub(MI_INT8, name.as_bytes(), &mut m);
        }
        m.extend(body);
        let mut e = Vec::new();
        e.extend(self.u32(MI_MATRIX));
        e.extend(self.u32(m.len() as u32));
        e.extend(m);
        e
    }

    fn push(&mut self, element: Vec<u8>) {
        match self.compress {
            Some(f) => {
                let z = f(&element);
                let mut e = Vec::new();
                e.extend(self.u32(MI_COMPRESSED));
                e.extend(self.u32(z.len() as u32));
                e.extend(z);
                self.elements.extend(e);
            }
            None => self.elements.extend(element),
        }
    }

    fn f64s(&self, v: &[f64]) -> Vec<u8> {
        v.iter()
            .flat_map(|x| {
                if self.big {
                    x.to_be_bytes()
                } else {
                    x.to_le_bytes()
                }
            })
            .collect()
    }

    /// A `double` array `rows×cols`, `data` column-major (MATLAB's order).
    pub fn double(mut self, name: &str, rows: usize, cols: usize, data: &[f64]) -> Self {
        assert_eq!(rows * cols, data.len());
        let mut body = Vec::new();
        self.sub(MI_DOUBLE, &self.f64s(data), &mut body);
        let e = self.matrix(MX_DOUBLE, 0, &[rows, cols], name, &body);
        self.push(e);
        self
    }

    /// A column vector of doubles.
    pub fn column(self, name: &str, data: &[f64]) -> Self {
        let n = data.len();
        self.double(name, n, 1, data)
    }

    /// A row vector of doubles.
    pub fn row(self, name: &str, data: &[f64]) -> Self {
        let n = data.len();
        self.double(name, 1, n, data)
    }

    /// A double scalar.
    pub fn scalar(self, name: &str, x: f64) -> Self {
        self.double(name, 1, 1, &[x])
    }

    /// A `double` array stored as `int16` data, as MATLAB does when every value is a small
    /// integer (the class stays `double`).
    pub fn double_as_int16(mut self, name: &str, data: &[i16]) -> Self {
        let bytes: Vec<u8> = data
            .iter()
            .flat_map(|x| {
                if self.big {
                    x.to_be_bytes()
                } else {
                    x.to_le_bytes()
                }
            })
            .collect();
        let mut body = Vec::new();
        self.sub(3, &bytes, &mut body);
        let e = self.matrix(MX_DOUBLE, 0, &[data.len(), 1], name, &body);
        self.push(e);
        self
    }

    /// An `int32` column.
    pub fn int32(mut self, name: &str, data: &[i32]) -> Self {
        let bytes: Vec<u8> = data.iter().flat_map(|x| self.u32(*x as u32)).collect();
        let mut body = Vec::new();
        self.sub(MI_INT32, &bytes, &mut body);
        let e = self.matrix(MX_INT32, 0, &[data.len(), 1], name, &body);
        self.push(e);
        self
    }

    /// A `logical` scalar.
    pub fn logical(mut self, name: &str, x: bool) -> Self {
        let mut body = Vec::new();
        self.sub(MI_UINT8, &[x as u8], &mut body);
        let e = self.matrix(MX_UINT8, 0x0200, &[1, 1], name, &body);
        self.push(e);
        self
    }

    /// A complex double column.
    pub fn complex(mut self, name: &str, re: &[f64], im: &[f64]) -> Self {
        let mut body = Vec::new();
        self.sub(MI_DOUBLE, &self.f64s(re), &mut body);
        self.sub(MI_DOUBLE, &self.f64s(im), &mut body);
        let e = self.matrix(MX_DOUBLE, 0x0800, &[re.len(), 1], name, &body);
        self.push(e);
        self
    }

    /// A `char` row vector (UTF-16 code units as `miUINT16`, as MATLAB writes them).
    pub fn text(mut self, name: &str, s: &str) -> Self {
        let units: Vec<u16> = s.encode_utf16().collect();
        let bytes: Vec<u8> = units
            .iter()
            .flat_map(|u| {
                if self.big {
                    u.to_be_bytes()
                } else {
                    u.to_le_bytes()
                }
            })
            .collect();
        let mut body = Vec::new();
        self.sub(MI_UINT16, &bytes, &mut body);
        let e = self.matrix(MX_CHAR, 0, &[1, units.len()], name, &body);
        self.push(e);
        self
    }

    /// A 1×1 `struct` with one field `a` holding a double scalar.
    pub fn structure(mut self, name: &str) -> Self {
        let mut body = Vec::new();
        self.small(MI_INT32, &self.u32(32), &mut body); // field name length
        let mut names = b"a".to_vec();
        names.resize(32, 0);
        self.sub(MI_INT8, &names, &mut body);
        // the field's value: a nameless double matrix inside the struct's element
        let mut fb = Vec::new();
        self.sub(MI_DOUBLE, &self.f64s(&[1.0]), &mut fb);
        body.extend(self.matrix(MX_DOUBLE, 0, &[1, 1], "", &fb));
        let e = self.matrix(MX_STRUCT, 0, &[1, 1], name, &body);
        self.push(e);
        self
    }

    /// The file's bytes.
    pub fn bytes(&self) -> Vec<u8> {
        let mut h = self.header_text.clone().into_bytes();
        h.resize(116, b' ');
        h.extend([0u8; 8]);
        if self.big {
            h.extend(self.version.to_be_bytes());
            h.extend(b"MI");
        } else {
            h.extend(self.version.to_le_bytes());
            h.extend(b"IM");
        }
        h.extend(&self.elements);
        h
    }

    /// Writes the file.
    pub fn write(&self, path: &std::path::Path) {
        std::fs::write(path, self.bytes()).unwrap();
    }
}

/// A zlib stream of stored (uncompressed) deflate blocks (RFC 1950/1951): valid for any
/// inflater, and needs no compression crate.
pub fn zlib_stored(data: &[u8]) -> Vec<u8> {
    let mut z = vec![0x78, 0x01];
    let chunks: Vec<&[u8]> = if data.is_empty() {
        vec![&[]]
    } else {
        data.chunks(65_535).collect()
    };
    for (i, c) in chunks.iter().enumerate() {
        z.push((i + 1 == chunks.len()) as u8);
        let n = c.len() as u16;
        z.extend(n.to_le_bytes());
        z.extend((!n).to_le_bytes());
        z.extend(*c);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for x in data {
        a = (a + *x as u32) % 65_521;
        b = (b + a) % 65_521;
    }
    z.extend(((b << 16) | a).to_be_bytes());
    z
}
