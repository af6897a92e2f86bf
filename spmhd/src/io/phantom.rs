//! Phantom's binary dump format, written and read over a plain struct ([`PhantomDump`]), so that
//! sarracen (`sarracen.read_phantom`) and splash open our dumps and we open Phantom's.
//!
//! Layout (spec `collapse.md` §5; Phantom `utils_dumpfiles.f90`, `readwrite_dumps.f90`):
//! Fortran unformatted sequential records, little-endian, each `[i32 n][n bytes][i32 n]`.
//! 1. `i32 60769, real 60878.0, i32 60878, i32 iversion, i32 690706` — the default real is f64 in a
//!    full dump, f32 in a small one; readers infer the sizes from this record.
//! 2. the file identifier, exactly 100 characters (`F`/`S` full/small, `T` tagged).
//! 3. the global header: for each of the 8 types in the fixed order (default int = i32, int*1,
//!    int*2, int*4, int*8, default real, real*4, real*8) a record `i32 nvars`, then (if nvars > 0) a
//!    record of nvars 16-character tags and a record of the nvars values. Repeated tags are arrays
//!    (e.g. `massoftype` ×8).
//! 4. `i32 nblocks_total`, then every block header (`i64 n, i32 nums[8]`, one record each), then the
//!    arrays block by block, by type in the order 1..8: a record with the 16-character tag, a
//!    record with n values.
//!
//! [`PhantomDump`] holds all of this; [`GasDump`] builds the dump a gas (+MHD, + non-ideal) run
//! writes from plain slices, with Phantom's tags and header values.
use crate::error::{invalid, Result, SpmhdError};
use std::path::Path;

/// Magic numbers of record 1 (`utils_dumpfiles.f90`).
const INT1: i32 = 60769;
const REAL1: f64 = 60878.0;
const INT2: i32 = 60878;
const INT3: i32 = 690706;
/// Length of the file identifier record.
pub const ID_LEN: usize = 100;
/// Length of every tag.
pub const TAG_LEN: usize = 16;

/// The eight types of Phantom's header sections and array blocks, in file order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    /// Default integer (i32 here).
    Int,
    Int1,
    Int2,
    Int4,
    Int8,
    /// Default real: f64 in a full dump, f32 in a small dump.
    Real,
    Real4,
    Real8,
}

impl Kind {
    pub const ALL: [Kind; 8] = [
        Kind::Int,
        Kind::Int1,
        Kind::Int2,
        Kind::Int4,
        Kind::Int8,
        Kind::Real,
        Kind::Real4,
        Kind::Real8,
    ];
    fn index(self) -> usize {
        self as usize
    }
    /// Bytes per value; the default real takes `real_bytes`.
    fn size(self, real_bytes: usize) -> usize {
        match self {
            Kind::Int | Kind::Int4 | Kind::Real4 => 4,
            Kind::Int1 => 1,
            Kind::Int2 => 2,
            Kind::Int8 | Kind::Real8 => 8,
            Kind::Real => real_bytes,
        }
    }
}

/// Values of one type. `Real` holds the default real in f64 whatever its width in the file; a small
/// dump (f32 default real) rounds it to f32 when written.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    Int(Vec<i32>),
    Int1(Vec<i8>),
    Int2(Vec<i16>),
    Int4(Vec<i32>),
    Int8(Vec<i64>),
    Real(Vec<f64>),
    Real4(Vec<f32>),
    Real8(Vec<f64>),
}

impl Values {
    pub fn kind(&self) -> Kind {
        match self {
            Values::Int(_) => Kind::Int,
            Values::Int1(_) => Kind::Int1,
            Values::Int2(_) => Kind::Int2,
            Values::Int4(_) => Kind::Int4,
            Values::Int8(_) => Kind::Int8,
            Values::Real(_) => Kind::Real,
            Values::Real4(_) => Kind::Real4,
            Values::Real8(_) => Kind::Real8,
        }
    }
    pub fn len(&self) -> usize {
        match self {
            Values::Int(v) | Values::Int4(v) => v.len(),
            Values::Int1(v) => v.len(),
            Values::Int2(v) => v.len(),
            Values::Int8(v) => v.len(),
            Values::Real(v) | Values::Real8(v) => v.len(),
            Values::Real4(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn empty(kind: Kind) -> Values {
        match kind {
            Kind::Int => Values::Int(Vec::new()),
            Kind::Int1 => Values::Int1(Vec::new()),
            Kind::Int2 => Values::Int2(Vec::new()),
            Kind::Int4 => Values::Int4(Vec::new()),
            Kind::Int8 => Values::Int8(Vec::new()),
            Kind::Real => Values::Real(Vec::new()),
            Kind::Real4 => Values::Real4(Vec::new()),
            Kind::Real8 => Values::Real8(Vec::new()),
        }
    }
    /// Value `i` as f64 (integers exactly up to 2⁵³).
    pub fn get_f64(&self, i: usize) -> Option<f64> {
        Some(match self {
            Values::Int(v) | Values::Int4(v) => *v.get(i)? as f64,
            Values::Int1(v) => *v.get(i)? as f64,
            Values::Int2(v) => *v.get(i)? as f64,
            Values::Int8(v) => *v.get(i)? as f64,
            Values::Real(v) | Values::Real8(v) => *v.get(i)?,
            Values::Real4(v) => *v.get(i)? as f64,
        })
    }
    /// All values as f64.
    pub fn to_f64(&self) -> Vec<f64> {
        (0..self.len()).filter_map(|i| self.get_f64(i)).collect()
    }
    fn extend(&mut self, other: &Values) {
        match (self, other) {
            (Values::Int(a), Values::Int(b)) | (Values::Int4(a), Values::Int4(b)) => {
                a.extend_from_slice(b)
            }
            (Values::Int1(a), Values::Int1(b)) => a.extend_from_slice(b),
            (Values::Int2(a), Values::Int2(b)) => a.extend_from_slice(b),
            (Values::Int8(a), Values::Int8(b)) => a.extend_from_slice(b),
            (Values::Real(a), Values::Real(b)) | (Values::Real8(a), Values::Real8(b)) => {
                a.extend_from_slice(b)
            }
            (Values::Real4(a), Values::Real4(b)) => a.extend_from_slice(b),
            _ => unreachable!("extend is called with values of one kind"),
        }
    }
    fn encode(&self, real_bytes: usize, out: &mut Vec<u8>) {
        match self {
            Values::Int(v) | Values::Int4(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Values::Int1(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Values::Int2(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Values::Int8(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Values::Real(v) if real_bytes == 4 => {
                v.iter().for_each(|&x| out.extend((x as f32).to_le_bytes()))
            }
            Values::Real(v) | Values::Real8(v) => {
                v.iter().for_each(|x| out.extend(x.to_le_bytes()))
            }
            Values::Real4(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
        }
    }
    fn decode(kind: Kind, real_bytes: usize, b: &[u8]) -> Values {
        fn chunks<const N: usize, T>(b: &[u8], f: impl Fn([u8; N]) -> T) -> Vec<T> {
            b.chunks_exact(N)
                .map(|c| f(c.try_into().expect("chunk of N bytes")))
                .collect()
        }
        match kind {
            Kind::Int => Values::Int(chunks(b, i32::from_le_bytes)),
            Kind::Int4 => Values::Int4(chunks(b, i32::from_le_bytes)),
            Kind::Int1 => Values::Int1(chunks(b, i8::from_le_bytes)),
            Kind::Int2 => Values::Int2(chunks(b, i16::from_le_bytes)),
            Kind::Int8 => Values::Int8(chunks(b, i64::from_le_bytes)),
            Kind::Real if real_bytes == 4 => {
                Values::Real(chunks(b, |c| f32::from_le_bytes(c) as f64))
            }
            Kind::Real => Values::Real(chunks(b, f64::from_le_bytes)),
            Kind::Real8 => Values::Real8(chunks(b, f64::from_le_bytes)),
            Kind::Real4 => Values::Real4(chunks(b, f32::from_le_bytes)),
        }
    }
}

/// One header section: the tags and values of one type, in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    pub tags: Vec<String>,
    pub values: Values,
}

/// The global header: one [`Section`] per [`Kind`], in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    sections: Vec<Section>,
}

impl Default for Header {
    fn default() -> Self {
        Header {
            sections: Kind::ALL
                .iter()
                .map(|&k| Section {
                    tags: Vec::new(),
                    values: Values::empty(k),
                })
                .collect(),
        }
    }
}

impl Header {
    pub fn section(&self, kind: Kind) -> &Section {
        &self.sections[kind.index()]
    }
    /// Appends `values` under `tag` (repeated for each value, as Phantom writes arrays).
    pub fn push(&mut self, tag: &str, values: Values) -> Result<()> {
        check_tag(tag)?;
        let s = &mut self.sections[values.kind().index()];
        s.tags.extend(vec![tag.to_string(); values.len()]);
        s.values.extend(&values);
        Ok(())
    }
    /// The values stored under `tag` in the section of `kind`, in order (one for a scalar).
    pub fn get(&self, kind: Kind, tag: &str) -> Vec<f64> {
        let s = self.section(kind);
        s.tags
            .iter()
            .enumerate()
            .filter(|(_, t)| t.as_str() == tag)
            .filter_map(|(i, _)| s.values.get_f64(i))
            .collect()
    }
    /// First value under `tag` in any section (types in file order), as f64.
    pub fn first(&self, tag: &str) -> Option<f64> {
        Kind::ALL
            .iter()
            .find_map(|&k| self.get(k, tag).first().copied())
    }
}

/// One array: a tag and one value per particle of the block.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub tag: String,
    pub values: Values,
}

/// An array block: `n` particles and their arrays, kept grouped by type in file order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Block {
    n: u64,
    arrays: Vec<Array>,
}

impl Block {
    pub fn new(n: usize) -> Block {
        Block {
            n: n as u64,
            arrays: Vec::new(),
        }
    }
    pub fn n(&self) -> usize {
        self.n as usize
    }
    /// The arrays, by type in file order and within a type in the order pushed.
    pub fn arrays(&self) -> &[Array] {
        &self.arrays
    }
    /// Adds an array of length n after the last array of its type. A tag used twice in a block is
    /// refused (sarracen would rename the second one).
    pub fn push(&mut self, tag: &str, values: Values) -> Result<()> {
        check_tag(tag)?;
        if values.len() as u64 != self.n {
            return Err(invalid(
                tag,
                values.len(),
                &format!("array length must equal the block's {} particles", self.n),
            ));
        }
        if self.get(tag).is_some() {
            return Err(invalid(
                tag,
                "a second array",
                "tag already used in this block",
            ));
        }
        let k = values.kind();
        let at = self.arrays.partition_point(|a| a.values.kind() <= k);
        self.arrays.insert(
            at,
            Array {
                tag: tag.to_string(),
                values,
            },
        );
        Ok(())
    }
    pub fn get(&self, tag: &str) -> Option<&Values> {
        self.arrays.iter().find(|a| a.tag == tag).map(|a| &a.values)
    }
    /// Number of arrays of each type (the block header's `nums`).
    pub fn nums(&self) -> [i32; 8] {
        let mut nums = [0; 8];
        for a in &self.arrays {
            nums[a.values.kind().index()] += 1;
        }
        nums
    }
}

/// A whole Phantom dump.
#[derive(Clone, Debug, PartialEq)]
pub struct PhantomDump {
    /// Bytes of the default real: 8 (full dump) or 4 (small dump).
    pub real_bytes: usize,
    /// `iversion` of record 1 (1 in Phantom's writer).
    pub iversion: i32,
    /// The 100-character identifier, trailing blanks removed.
    pub file_identifier: String,
    pub header: Header,
    /// All blocks (4 per MPI task with MHD: hydro, sinks, unused, MHD).
    pub blocks: Vec<Block>,
}

fn check_tag(tag: &str) -> Result<()> {
    if tag.is_empty() || tag.len() > TAG_LEN || !tag.is_ascii() || tag.ends_with(' ') {
        return Err(invalid(
            "tag",
            format!("{tag:?}"),
            "must be 1 to 16 ASCII characters without trailing blanks",
        ));
    }
    Ok(())
}

fn padded(s: &str, len: usize) -> Vec<u8> {
    let mut b = s.as_bytes().to_vec();
    b.resize(len, b' ');
    b
}

/// Appends one Fortran record (4-byte length markers around the payload).
fn record(out: &mut Vec<u8>, payload: &[u8]) -> Result<()> {
    let n = i32::try_from(payload.len()).map_err(|_| {
        invalid(
            "record length",
            payload.len(),
            "larger than a 4-byte Fortran record marker holds",
        )
    })?;
    out.extend(n.to_le_bytes());
    out.extend_from_slice(payload);
    out.extend(n.to_le_bytes());
    Ok(())
}

impl PhantomDump {
    /// The file's bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let rb = self.real_bytes;
        if rb != 4 && rb != 8 {
            return Err(invalid(
                "real_bytes",
                rb,
                "must be 8 (full dump) or 4 (small dump)",
            ));
        }
        if self.file_identifier.len() > ID_LEN || !self.file_identifier.is_ascii() {
            return Err(invalid(
                "file_identifier",
                format!("{:?}", self.file_identifier),
                "must be at most 100 ASCII characters",
            ));
        }
        let cap: usize = self
            .blocks
            .iter()
            .map(|b| b.n() * 8 * (b.arrays.len() + 1))
            .sum();
        let mut out = Vec::with_capacity(cap + 4096);
        let mut r1 = Vec::new();
        r1.extend(INT1.to_le_bytes());
        Values::Real(vec![REAL1]).encode(rb, &mut r1);
        r1.extend(INT2.to_le_bytes());
        r1.extend(self.iversion.to_le_bytes());
        r1.extend(INT3.to_le_bytes());
        record(&mut out, &r1)?;
        record(&mut out, &padded(&self.file_identifier, ID_LEN))?;
        for s in &self.header.sections {
            let n = s.values.len();
            if s.tags.len() != n {
                return Err(invalid(
                    "header section",
                    format!("{:?}: {} tags, {n} values", s.values.kind(), s.tags.len()),
                    "needs one tag per value",
                ));
            }
            record(&mut out, &(n as i32).to_le_bytes())?;
            if n > 0 {
                let tags: Vec<u8> = s.tags.iter().flat_map(|t| padded(t, TAG_LEN)).collect();
                record(&mut out, &tags)?;
                let mut v = Vec::with_capacity(n * 8);
                s.values.encode(rb, &mut v);
                record(&mut out, &v)?;
            }
        }
        record(&mut out, &(self.blocks.len() as i32).to_le_bytes())?;
        for b in &self.blocks {
            let mut h = Vec::with_capacity(40);
            h.extend(b.n.to_le_bytes());
            for k in b.nums() {
                h.extend(k.to_le_bytes());
            }
            record(&mut out, &h)?;
        }
        let mut buf = Vec::new();
        for b in &self.blocks {
            for a in &b.arrays {
                record(&mut out, &padded(&a.tag, TAG_LEN))?;
                buf.clear();
                a.values.encode(rb, &mut buf);
                record(&mut out, &buf)?;
            }
        }
        Ok(out)
    }

    /// Parses a dump from its bytes; `name` labels errors (the path).
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<PhantomDump> {
        let mut r = Reader {
            b: bytes,
            at: 0,
            name,
        };
        let r1 = r.record()?;
        // (i32, f64, i32, i32, i32) = 24 bytes in a full dump, (i32, f32, ...) = 20 in a small one.
        let rb = match r1.len() {
            24 => 8,
            20 => 4,
            n => {
                return Err(r.err(&format!(
                    "first record is {n} bytes; a little-endian Phantom dump with 4-byte default \
                     integers has 24 (real*8) or 20 (real*4)"
                )))
            }
        };
        let i32_at = |o: usize| i32::from_le_bytes(r1[o..o + 4].try_into().expect("4 bytes"));
        let real1 = Values::decode(Kind::Real, rb, &r1[4..4 + rb]).to_f64()[0];
        let (i1, i2, iversion, i3) = (i32_at(0), i32_at(4 + rb), i32_at(8 + rb), i32_at(12 + rb));
        if (i1, i2, i3) != (INT1, INT2, INT3) || real1 != REAL1 {
            return Err(r.err(&format!(
                "first record holds ({i1}, {real1}, {i2}, {i3}), not Phantom's \
                 ({INT1}, {REAL1}, {INT2}, {INT3})"
            )));
        }
        let id = r.record()?;
        if id.len() != ID_LEN {
            return Err(r.err(&format!(
                "file identifier is {} bytes, not {ID_LEN}",
                id.len()
            )));
        }
        let file_identifier = ascii(id)
            .ok_or_else(|| r.err("file identifier is not ASCII"))?
            .trim_end()
            .to_string();
        let mut header = Header::default();
        for kind in Kind::ALL {
            let n = r.count("header section length")?;
            if n == 0 {
                continue;
            }
            let tags = r.tags(n)?;
            let raw = r.record()?;
            let size = kind.size(rb);
            if raw.len() != n * size {
                return Err(r.err(&format!(
                    "{kind:?} header values are {} bytes, expected {n} × {size}",
                    raw.len()
                )));
            }
            header.sections[kind.index()] = Section {
                tags,
                values: Values::decode(kind, rb, raw),
            };
        }
        let nblocks = r.count("number of blocks")?;
        let mut heads = Vec::with_capacity(nblocks);
        for _ in 0..nblocks {
            let h = r.record()?;
            if h.len() != 40 {
                return Err(r.err(&format!(
                    "block header is {} bytes, expected 40 (i64 n, 8 × i32)",
                    h.len()
                )));
            }
            let n = i64::from_le_bytes(h[0..8].try_into().expect("8 bytes"));
            let nums: Vec<i32> = h[8..]
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes")))
                .collect();
            if n < 0 || nums.iter().any(|&k| k < 0) {
                return Err(r.err(&format!("block header n = {n}, nums = {nums:?}")));
            }
            heads.push((n as u64, nums));
        }
        let mut blocks = Vec::with_capacity(nblocks);
        for (n, nums) in heads {
            let mut block = Block { n, arrays: vec![] };
            for (kind, &count) in Kind::ALL.iter().zip(&nums) {
                for _ in 0..count {
                    let tag = r.tags(1)?.remove(0);
                    let raw = r.record()?;
                    let size = kind.size(rb);
                    if raw.len() as u64 != n * size as u64 {
                        return Err(r.err(&format!(
                            "array `{tag}` is {} bytes, expected {n} × {size}",
                            raw.len()
                        )));
                    }
                    block.arrays.push(Array {
                        tag,
                        values: Values::decode(*kind, rb, raw),
                    });
                }
            }
            blocks.push(block);
        }
        if r.at != bytes.len() {
            return Err(r.err(&format!(
                "{} bytes after the last array block",
                bytes.len() - r.at
            )));
        }
        Ok(PhantomDump {
            real_bytes: rb,
            iversion,
            file_identifier,
            header,
            blocks,
        })
    }

    /// Writes the dump to `<path>.tmp`, syncs, then renames it to `path`.
    pub fn write(&self, path: &Path) -> Result<()> {
        super::write_atomically(path, &self.to_bytes()?)
    }

    pub fn read(path: &Path) -> Result<PhantomDump> {
        let (bytes, name) = super::read_all(path)?;
        PhantomDump::from_bytes(&bytes, &name)
    }

    /// An array of the gas, as sarracen sees it: every block but the sinks' (the second of each
    /// group of four) joined column-wise; here the first block that holds `tag`, other than block 2.
    pub fn array(&self, tag: &str) -> Option<&Values> {
        self.blocks
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 4 != 1)
            .find_map(|(_, b)| b.get(tag))
    }
}

fn ascii(b: &[u8]) -> Option<&str> {
    if b.is_ascii() {
        std::str::from_utf8(b).ok()
    } else {
        None
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
    name: &'a str,
}

impl<'a> Reader<'a> {
    fn err(&self, why: &str) -> SpmhdError {
        SpmhdError::Dump {
            path: self.name.into(),
            why: format!("{why} (record ending at byte {})", self.at),
        }
    }
    fn marker(&mut self) -> Result<usize> {
        let s = self
            .b
            .get(self.at..self.at + 4)
            .ok_or_else(|| self.err("truncated: no record marker"))?;
        self.at += 4;
        let n = i32::from_le_bytes(s.try_into().expect("4 bytes"));
        usize::try_from(n).map_err(|_| self.err(&format!("negative record length {n}")))
    }
    /// One record's payload; both markers must agree.
    fn record(&mut self) -> Result<&'a [u8]> {
        let n = self.marker()?;
        if self.b.len() - self.at < n {
            return Err(self.err(&format!(
                "truncated: record of {n} bytes, {} left",
                self.b.len() - self.at
            )));
        }
        let payload = &self.b[self.at..self.at + n];
        self.at += n;
        let end = self.marker()?;
        if end != n {
            return Err(self.err(&format!("record markers differ: {n} and {end}")));
        }
        Ok(payload)
    }
    fn count(&mut self, what: &str) -> Result<usize> {
        let r = self.record()?;
        if r.len() != 4 {
            return Err(self.err(&format!("{what}: record of {} bytes, not 4", r.len())));
        }
        let n = i32::from_le_bytes(r.try_into().expect("4 bytes"));
        usize::try_from(n).map_err(|_| self.err(&format!("{what} = {n}")))
    }
    fn tags(&mut self, n: usize) -> Result<Vec<String>> {
        let r = self.record()?;
        if r.len() != n * TAG_LEN {
            return Err(self.err(&format!(
                "{} bytes of tags, expected {n} × {TAG_LEN}",
                r.len()
            )));
        }
        r.chunks_exact(TAG_LEN)
            .map(|c| {
                ascii(c)
                    .map(|s| s.trim_end().to_string())
                    .ok_or_else(|| self.err("tag is not ASCII"))
            })
            .collect()
    }
}

// ---------------------------------------------------------------------------------------------
// A gas (+ MHD) dump from plain slices.

/// Phantom's particle types (`part.F90`): gas 1, boundary 3.
pub const IGAS: i8 = 1;
pub const IBOUNDARY: i8 = 3;
/// Phantom's `maxtypes`.
pub const MAXTYPES: usize = 8;

/// Code units in cgs. The field unit follows (`units.f90`): umagfd = umass/(utime √(umass udist/4π)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Units {
    pub udist: f64,
    pub umass: f64,
    pub utime: f64,
}

impl Units {
    pub fn umagfd(&self) -> f64 {
        self.umass / (self.utime * (self.umass * self.udist / (4.0 * std::f64::consts::PI)).sqrt())
    }
}

/// Run parameters Phantom keeps in the header (code units). Unused ones may stay at their default.
#[derive(Clone, Debug, PartialEq)]
pub struct RunValues {
    pub time: f64,
    pub dtmax: f64,
    pub gamma: f64,
    /// K = c_s² of the isothermal/barotropic EOS; the header also carries RK2 = 1.5 K.
    pub polyk: f64,
    pub polyk2: f64,
    pub rhozero: f64,
    pub hfact: f64,
    pub tolh: f64,
    pub c_cour: f64,
    pub c_force: f64,
    pub alpha: f64,
    pub alphau: f64,
    pub alphab: f64,
    pub ieos: i32,
    /// (xmin, xmax, ymin, ymax, zmin, zmax).
    pub bounds: [f64; 6],
    /// Header `Bextx`, `Bexty`, `Bextz` (the sphere-in-box writes +B0 in z; no force uses it).
    pub bext: [f64; 3],
    pub units: Units,
    /// Up to 16 characters after `FT:Phantom:` in the file identifier (our version).
    pub version: String,
    /// Further real*8 header values (tag, value) after Phantom's, e.g. what a restart needs beyond
    /// them (the step number, the last step's limits); Phantom and sarracen keep unknown tags.
    pub extra_header: Vec<(String, f64)>,
}

impl Default for RunValues {
    fn default() -> Self {
        RunValues {
            time: 0.0,
            dtmax: 0.0,
            gamma: 1.0,
            polyk: 0.0,
            polyk2: 0.0,
            rhozero: 0.0,
            hfact: 1.2,
            tolh: 1e-4,
            c_cour: 0.3,
            c_force: 0.25,
            alpha: 1.0,
            alphau: 1.0,
            alphab: 1.0,
            ieos: 1,
            bounds: [0.0; 6],
            bext: [0.0; 3],
            units: Units {
                udist: 1.0,
                umass: 1.0,
                utime: 1.0,
            },
            version: "spmhd".into(),
            extra_header: Vec::new(),
        }
    }
}

/// Non-ideal MHD arrays (code units, Phantom's block-4 tags `eta_{OR}`, `eta_{HE}`, `eta_{AD}`,
/// `ne/n`).
#[derive(Clone, Copy, Debug)]
pub struct NonIdealSlices<'a> {
    /// (η_OR, η_HE, η_AD) per particle.
    pub eta: &'a [[f64; 3]],
    /// Electron fraction n_e/n per particle.
    pub ne_over_n: &'a [f64],
}

/// MHD arrays of block 4.
#[derive(Clone, Copy, Debug)]
pub struct MhdSlices<'a> {
    /// B (code units, not B/ρ).
    pub b: &'a [[f64; 3]],
    /// ψ/c_h as Phantom evolves it (zeros without cleaning).
    pub psi: Option<&'a [f64]>,
    pub divb: &'a [f64],
    pub curlb: &'a [[f64; 3]],
    pub nonideal: Option<NonIdealSlices<'a>>,
}

/// The particle arrays of a gas dump (code units). `mass` must be one value per particle type
/// (Phantom stores masses per type only).
#[derive(Clone, Copy, Debug)]
pub struct GasSlices<'a> {
    pub x: &'a [[f64; 3]],
    pub v: &'a [[f64; 3]],
    pub h: &'a [f64],
    pub mass: &'a [f64],
    /// Phantom types (1 gas, 3 boundary, …); all gas when absent. `itype` is written only when
    /// more than one type is present, as Phantom does.
    pub itype: Option<&'a [i8]>,
    pub pressure: Option<&'a [f64]>,
    /// Cullen–Dehnen α (real*4).
    pub alpha: Option<&'a [f64]>,
    pub divv: Option<&'a [f64]>,
    pub mhd: Option<MhdSlices<'a>>,
    /// Sink particles (block 2), if any.
    pub sinks: Option<SinkSlices<'a>>,
    /// Extra real*8 arrays appended to block 1 for an exact restart; readers that do not know them
    /// (sarracen, splash) show them as further columns. x, v, B, ψ, P, η and n_e/n already travel
    /// in f64; what a restart of the harness's state (`dump.rs`) needs besides, as per-particle
    /// arrays: `h8` (h; Phantom's h is real*4), the rates of the last force evaluation `ax ay az`,
    /// `dudt`, `dBx/rho dt`…, `dpsidt`, `u`, `B/rho` components, `divv8`, `curlvx`…, `alpha8`,
    /// `ddivvdt`, `alphaloc`, `omega`, `rho8`, `cs`, `gradB`, `divB8`, `curlBx8`… (the real*4
    /// copies round). Not per-particle and so not expressible here: the nicil warm-start network
    /// state (a vector per particle) and the split integrators' neighbour list.
    pub extra: &'a [(&'a str, &'a [f64])],
}

/// Sink particles (Phantom's block 2): a subset of Phantom's `xyzmh_ptmass` columns (x, y, z, m,
/// h = accretion radius, hsoft, maccreted, spinx, spiny, spinz) and vx, vy, vz, all default real.
#[derive(Clone, Copy, Debug)]
pub struct SinkSlices<'a> {
    pub x: &'a [[f64; 3]],
    pub v: &'a [[f64; 3]],
    pub m: &'a [f64],
    /// Accretion radius.
    pub h: &'a [f64],
    /// Softening length (0: none).
    pub hsoft: &'a [f64],
    pub maccreted: &'a [f64],
    /// Spin angular momentum.
    pub spin: &'a [[f64; 3]],
}

/// Builder of the full dump a gas run writes, in Phantom's layout (spec §5.3–5.4): 4 blocks (gas;
/// sinks, none; unused; MHD), Phantom's header tags with the values we know.
pub struct GasDump;

impl GasDump {
    /// Builds the dump; errors name the array or particle that does not fit.
    pub fn build(run: &RunValues, p: &GasSlices) -> Result<PhantomDump> {
        let n = p.x.len();
        let check = |name: &str, len: usize| -> Result<()> {
            if len != n {
                return Err(invalid(
                    name,
                    len,
                    &format!("length must equal the {n} particles of x"),
                ));
            }
            Ok(())
        };
        check("v", p.v.len())?;
        check("h", p.h.len())?;
        check("mass", p.mass.len())?;
        if let Some(t) = p.itype {
            check("itype", t.len())?;
        }
        for (name, s) in [
            ("pressure", p.pressure),
            ("alpha", p.alpha),
            ("divv", p.divv),
        ] {
            if let Some(s) = s {
                check(name, s.len())?;
            }
        }
        for (name, s) in p.extra {
            check(name, s.len())?;
        }
        for (i, &h) in p.h.iter().enumerate() {
            if !(h.is_finite() && h > 0.0 && h <= f32::MAX as f64) {
                return Err(SpmhdError::BadParticle {
                    index: i,
                    what: "h",
                    value: h,
                });
            }
        }
        let itype = |i: usize| p.itype.map_or(IGAS, |t| t[i]);
        let mut npartoftype = [0i64; MAXTYPES];
        let mut massoftype = [0.0f64; MAXTYPES];
        for i in 0..n {
            let t = itype(i);
            if !(1..=MAXTYPES as i8).contains(&t) {
                return Err(SpmhdError::BadParticle {
                    index: i,
                    what: "itype",
                    value: t as f64,
                });
            }
            let k = (t - 1) as usize;
            if npartoftype[k] == 0 {
                massoftype[k] = p.mass[i];
            } else if p.mass[i] != massoftype[k] {
                return Err(SpmhdError::BadParticle {
                    index: i,
                    what: "mass (Phantom stores one mass per type; this differs from the type's first)",
                    value: p.mass[i],
                });
            }
            npartoftype[k] += 1;
        }
        let ntypes_present = npartoftype.iter().filter(|&&c| c > 0).count();

        // Global header (spec §5.3, Phantom readwrite_dumps_common.f90).
        let mut hd = Header::default();
        let nparttot = n as i64;
        let ntypes = MAXTYPES as i64;
        let mut ints = vec![nparttot as i32, ntypes as i32];
        ints.extend(npartoftype.iter().map(|&c| c as i32));
        hd.push("nparttot", Values::Int(vec![ints[0]]))?;
        hd.push("ntypes", Values::Int(vec![ints[1]]))?;
        hd.push("npartoftype", Values::Int(ints[2..].to_vec()))?;
        for (tag, v) in [
            ("nblocks", 1),
            ("nptmass", p.sinks.map_or(0, |s| s.x.len() as i32)),
            ("ndustlarge", 0),
            ("ndustsmall", 0),
            ("idust", 7),
            ("idtmax_n", 1),
            ("idtmax_frac", 0),
            ("idumpfile", 0),
            ("majorv", 0),
            ("minorv", 1),
            ("microv", 0),
            ("isink", 0),
        ] {
            hd.push(tag, Values::Int(vec![v]))?;
        }
        hd.push("nparttot", Values::Int8(vec![nparttot]))?;
        hd.push("ntypes", Values::Int8(vec![ntypes]))?;
        hd.push("npartoftype", Values::Int8(npartoftype.to_vec()))?;
        hd.push("iexternalforce", Values::Int4(vec![0]))?;
        hd.push("ieos", Values::Int4(vec![run.ieos]))?;
        let reals: [(&str, f64); 16] = [
            ("gamma", run.gamma),
            ("RK2", 1.5 * run.polyk),
            ("polyk2", run.polyk2),
            ("qfacdisc", 0.75),
            ("qfacdisc2", 0.75),
            ("cs_min", 0.0),
            ("time", run.time),
            ("dtmax", run.dtmax),
            ("rhozero", run.rhozero),
            ("hfact", run.hfact),
            ("tolh", run.tolh),
            ("C_cour", run.c_cour),
            ("C_force", run.c_force),
            ("alpha", run.alpha),
            ("alphau", run.alphau),
            ("alphaB", run.alphab),
        ];
        for (tag, v) in reals {
            hd.push(tag, Values::Real(vec![v]))?;
        }
        hd.push("massoftype", Values::Real(massoftype.to_vec()))?;
        for (tag, v) in [
            ("Bextx", run.bext[0]),
            ("Bexty", run.bext[1]),
            ("Bextz", run.bext[2]),
            ("dum", 0.0),
        ] {
            hd.push(tag, Values::Real(vec![v]))?;
        }
        for (tag, v) in ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
            .iter()
            .zip(run.bounds)
        {
            hd.push(tag, Values::Real(vec![v]))?;
        }
        for tag in [
            "get_conserv",
            "mtot_in",
            "etot_in",
            "angtot_in",
            "totmom_in",
        ] {
            // get_conserv = 1: Phantom recomputes the initial conserved totals on restart.
            let v = if tag == "get_conserv" { 1.0 } else { 0.0 };
            hd.push(tag, Values::Real(vec![v]))?;
        }
        let u = run.units;
        for (tag, v) in [
            ("udist", u.udist),
            ("umass", u.umass),
            ("utime", u.utime),
            ("umagfd", u.umagfd()),
        ] {
            hd.push(tag, Values::Real8(vec![v]))?;
        }
        for (tag, v) in &run.extra_header {
            hd.push(tag, Values::Real8(vec![*v]))?;
        }

        // Block 1: gas.
        let mut b1 = Block::new(n);
        b1.push("iorig", Values::Int8((1..=n as i64).collect()))?;
        if ntypes_present > 1 {
            b1.push("itype", Values::Int1((0..n).map(itype).collect()))?;
        }
        let comp = |v: &[[f64; 3]], d: usize| v.iter().map(|x| x[d]).collect::<Vec<f64>>();
        for (d, tag) in ["x", "y", "z"].iter().enumerate() {
            b1.push(tag, Values::Real(comp(p.x, d)))?;
        }
        for (d, tag) in ["vx", "vy", "vz"].iter().enumerate() {
            b1.push(tag, Values::Real(comp(p.v, d)))?;
        }
        if let Some(s) = p.pressure {
            b1.push("pressure", Values::Real(s.to_vec()))?;
        }
        let r4 = |s: &[f64]| Values::Real4(s.iter().map(|&x| x as f32).collect());
        b1.push("h", r4(p.h))?;
        if let Some(s) = p.alpha {
            b1.push("alpha", r4(s))?;
        }
        if let Some(s) = p.divv {
            b1.push("divv", r4(s))?;
        }
        for (tag, s) in p.extra {
            b1.push(tag, Values::Real8(s.to_vec()))?;
        }

        // Block 4: MHD (same length as block 1, as sarracen joins them column-wise).
        let mut b4 = Block::new(0);
        if let Some(m) = &p.mhd {
            check("B", m.b.len())?;
            check("divB", m.divb.len())?;
            check("curlB", m.curlb.len())?;
            b4 = Block::new(n);
            for (d, tag) in ["Bx", "By", "Bz"].iter().enumerate() {
                b4.push(tag, Values::Real(comp(m.b, d)))?;
            }
            match m.psi {
                Some(s) => {
                    check("psi", s.len())?;
                    b4.push("psi", Values::Real(s.to_vec()))?
                }
                None => b4.push("psi", Values::Real(vec![0.0; n]))?,
            }
            if let Some(ni) = &m.nonideal {
                check("eta", ni.eta.len())?;
                check("ne/n", ni.ne_over_n.len())?;
                for (d, tag) in ["eta_{OR}", "eta_{HE}", "eta_{AD}"].iter().enumerate() {
                    b4.push(tag, Values::Real(comp(ni.eta, d)))?;
                }
                b4.push("ne/n", Values::Real(ni.ne_over_n.to_vec()))?;
            }
            b4.push("divB", r4(m.divb))?;
            for (d, tag) in ["curlBx", "curlBy", "curlBz"].iter().enumerate() {
                b4.push(tag, r4(&comp(m.curlb, d)))?;
            }
        }
        let flags = if p.mhd.is_some() {
            "mhd+clean"
        } else {
            "hydro"
        };
        let mut version = run.version.clone();
        version.truncate(40);
        let file_identifier = format!("FT:Phantom:{version} ({flags})");
        Ok(PhantomDump {
            real_bytes: 8,
            iversion: 1,
            file_identifier,
            header: hd,
            blocks: vec![b1, sink_block(p.sinks)?, Block::new(0), b4],
        })
    }
}

fn sink_block(s: Option<SinkSlices>) -> Result<Block> {
    let Some(s) = s else {
        return Ok(Block::new(0));
    };
    let n = s.x.len();
    let mut b = Block::new(n);
    let comp = |v: &[[f64; 3]], d: usize| v.iter().map(|x| x[d]).collect::<Vec<f64>>();
    let cols: [(&str, Vec<f64>); 13] = [
        ("x", comp(s.x, 0)),
        ("y", comp(s.x, 1)),
        ("z", comp(s.x, 2)),
        ("m", s.m.to_vec()),
        ("h", s.h.to_vec()),
        ("hsoft", s.hsoft.to_vec()),
        ("maccreted", s.maccreted.to_vec()),
        ("spinx", comp(s.spin, 0)),
        ("spiny", comp(s.spin, 1)),
        ("spinz", comp(s.spin, 2)),
        ("vx", comp(s.v, 0)),
        ("vy", comp(s.v, 1)),
        ("vz", comp(s.v, 2)),
    ];
    for (tag, v) in cols {
        // Block::push names a column whose length differs from the sinks' x.
        b.push(tag, Values::Real(v))
            .map_err(|e| invalid(&format!("sink {tag}"), e, "one value per sink"))?;
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize, nonideal: bool) -> PhantomDump {
        let x: Vec<[f64; 3]> = (0..n)
            .map(|i| [i as f64 * 0.1, -(i as f64), 1.0 / (i as f64 + 3.0)])
            .collect();
        let v: Vec<[f64; 3]> = x.iter().map(|p| [p[1], p[2], p[0]]).collect();
        let h: Vec<f64> = (0..n).map(|i| 0.05 + 1e-3 * i as f64).collect();
        let mass = vec![1e-3; n];
        let b: Vec<[f64; 3]> = (0..n).map(|i| [0.1, 0.2 * i as f64, -0.3]).collect();
        let divb: Vec<f64> = (0..n).map(|i| 1e-4 * i as f64).collect();
        let eta: Vec<[f64; 3]> = (0..n).map(|i| [1.0, -2.0 * i as f64, 3.0]).collect();
        let ne: Vec<f64> = (0..n).map(|i| 1e-12 * (i + 1) as f64).collect();
        let h8 = h.clone();
        let extra: Vec<(&str, &[f64])> = vec![("h8", &h8)];
        let itype: Vec<i8> = (0..n)
            .map(|i| if i == 0 { IBOUNDARY } else { IGAS })
            .collect();
        let mass_t: Vec<f64> = itype
            .iter()
            .map(|&t| if t == IGAS { 1e-3 } else { 2e-3 })
            .collect();
        let slices = GasSlices {
            x: &x,
            v: &v,
            h: &h,
            mass: if nonideal { &mass_t } else { &mass },
            itype: nonideal.then_some(&itype[..]),
            pressure: None,
            alpha: None,
            divv: None,
            mhd: Some(MhdSlices {
                b: &b,
                psi: None,
                divb: &divb,
                curlb: &b,
                nonideal: nonideal.then_some(NonIdealSlices {
                    eta: &eta,
                    ne_over_n: &ne,
                }),
            }),
            sinks: None,
            extra: &extra,
        };
        let run = RunValues {
            time: 0.25,
            hfact: 1.2,
            units: Units {
                udist: 1e16,
                umass: 1.9891e33,
                utime: 2.0e12,
            },
            ..RunValues::default()
        };
        GasDump::build(&run, &slices).unwrap()
    }

    #[test]
    fn round_trip_is_identical() {
        for nonideal in [false, true] {
            let d = sample(17, nonideal);
            let bytes = d.to_bytes().unwrap();
            let back = PhantomDump::from_bytes(&bytes, "mem").unwrap();
            assert_eq!(back, d, "nonideal = {nonideal}");
            assert_eq!(back.to_bytes().unwrap(), bytes);
            let nums4 = d.blocks[3].nums();
            let want = if nonideal {
                [0, 0, 0, 0, 0, 8, 4, 0]
            } else {
                [0, 0, 0, 0, 0, 4, 4, 0]
            };
            assert_eq!(nums4, want, "block 4 nums as Phantom (spec §5.4)");
            // iorig (int*8), x..vz (real), h (real4), h8 (real8); itype (int*1) only with two types.
            let want1 = if nonideal {
                [0, 1, 0, 0, 1, 6, 1, 1]
            } else {
                [0, 0, 0, 0, 1, 6, 1, 1]
            };
            assert_eq!(d.blocks[0].nums(), want1);
        }
    }

    /// Through a file, with a sink block and extra header values.
    #[test]
    fn file_round_trip_with_sinks() {
        let x = [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]];
        let h = [0.1, 0.2];
        let m = [1e-3; 2];
        let sx = [[0.5, 0.5, 0.5]];
        let s = GasSlices {
            x: &x,
            v: &x,
            h: &h,
            mass: &m,
            itype: None,
            pressure: Some(&h),
            alpha: Some(&h),
            divv: Some(&h),
            mhd: None,
            sinks: Some(SinkSlices {
                x: &sx,
                v: &sx,
                m: &[0.1],
                h: &[0.01],
                hsoft: &[0.0],
                maccreted: &[0.0],
                spin: &sx,
            }),
            extra: &[],
        };
        let run = RunValues {
            extra_header: vec![("step".into(), 1234.0)],
            ..RunValues::default()
        };
        let d = GasDump::build(&run, &s).unwrap();
        assert_eq!(d.header.get(Kind::Int, "nptmass"), vec![1.0]);
        assert_eq!(d.header.get(Kind::Real8, "step"), vec![1234.0]);
        assert_eq!(d.blocks[1].nums(), [0, 0, 0, 0, 0, 13, 0, 0]);
        let dir = std::env::temp_dir().join(format!("phantom_rt_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("dump_00000");
        d.write(&path).unwrap();
        let back = PhantomDump::read(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(back, d);
        // `array` skips the sinks' block: x is the gas's.
        assert_eq!(back.array("x").unwrap().to_f64(), vec![0.0, 3.0]);
        let bad = GasSlices {
            sinks: Some(SinkSlices {
                m: &[0.1, 0.2],
                ..s.sinks.unwrap()
            }),
            ..s
        };
        let e = GasDump::build(&run, &bad).unwrap_err();
        assert!(e.to_string().contains("sink m"), "{e}");
    }

    #[test]
    fn small_dump_round_trip() {
        let mut d = PhantomDump {
            real_bytes: 4,
            iversion: 1,
            file_identifier: "ST:Phantom:test".into(),
            header: Header::default(),
            blocks: vec![Block::new(3)],
        };
        d.header.push("time", Values::Real(vec![0.5])).unwrap();
        d.blocks[0]
            .push("x", Values::Real(vec![0.25, -1.5, 3.0]))
            .unwrap();
        let bytes = d.to_bytes().unwrap();
        // Record 1 with a real*4: 4 + 4 + 4 + 4 + 4 payload bytes.
        assert_eq!(&bytes[0..4], &20i32.to_le_bytes());
        assert_eq!(PhantomDump::from_bytes(&bytes, "mem").unwrap(), d);
    }

    /// The first records byte by byte against spec §5.1–5.3.
    #[test]
    fn first_records_match_the_spec() {
        let d = sample(5, false);
        let b = d.to_bytes().unwrap();
        let i32_at = |o: usize| i32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
        // Record 1: [24] 60769 60878.0 60878 1 690706 [24].
        assert_eq!(i32_at(0), 24);
        assert_eq!(i32_at(4), 60769);
        assert_eq!(f64_at(8), 60878.0);
        assert_eq!(i32_at(16), 60878);
        assert_eq!(i32_at(20), 1);
        assert_eq!(i32_at(24), 690706);
        assert_eq!(i32_at(28), 24);
        // Record 2: [100] identifier, blank padded [100]; F = full, T = tagged.
        assert_eq!(i32_at(32), 100);
        let id = &b[36..136];
        assert!(id.starts_with(b"FT:Phantom:"));
        assert_eq!(*id.last().unwrap(), b' ');
        assert_eq!(i32_at(136), 100);
        // Section 1 (default int): [4] nvars [4], tags record, values record.
        let nint = 2 + 8 + 12;
        assert_eq!(i32_at(140), 4);
        assert_eq!(i32_at(144), nint);
        assert_eq!(i32_at(148), 4);
        assert_eq!(i32_at(152), 16 * nint);
        assert_eq!(&b[156..172], b"nparttot        ");
        assert_eq!(&b[172..188], b"ntypes          ");
        assert_eq!(&b[188..204], b"npartoftype     ");
        let vals = 156 + 16 * nint as usize + 4;
        assert_eq!(i32_at(vals), 4 * nint);
        assert_eq!(i32_at(vals + 4), 5, "nparttot");
        assert_eq!(i32_at(vals + 8), 8, "ntypes = maxtypes");
        assert_eq!(i32_at(vals + 12), 5, "npartoftype(1) = gas");
        // Sections 2 and 3 (int*1, int*2) are empty: one record with nvars = 0 each.
        let s2 = vals + 4 + 4 * nint as usize + 4;
        assert_eq!(
            &b[s2..s2 + 24],
            &[4, 0, 0, 0, 0, 0, 0, 0, 4, 0, 0, 0, 4, 0, 0, 0, 0, 0, 0, 0, 4, 0, 0, 0]
        );
        // Section 5 (int*8) after section 4 (int*4: iexternalforce, ieos).
        let s4 = s2 + 24;
        assert_eq!(i32_at(s4 + 4), 2);
        assert_eq!(&b[s4 + 16..s4 + 32], b"iexternalforce  ");
    }

    #[test]
    fn header_lookups() {
        let d = sample(4, false);
        let hd = &d.header;
        assert_eq!(hd.get(Kind::Real, "massoftype").len(), 8);
        assert_eq!(hd.get(Kind::Real, "massoftype")[0], 1e-3);
        assert_eq!(hd.first("hfact"), Some(1.2));
        assert_eq!(hd.get(Kind::Int8, "npartoftype")[0], 4.0);
        // umagfd = umass/(utime √(umass udist/4π)); spec collapse.md §1 quotes 1.82133948e-2 G for
        // udist = 1e16 cm, umass = 1 M_sun, G = 1 (utime = √(udist³/(G umass))).
        let g = 6.672041e-8;
        let u = Units {
            udist: 1e16,
            umass: 1.9891e33,
            utime: (1e48f64 / (g * 1.9891e33)).sqrt(),
        };
        let rel = (u.umagfd() / 1.82133948e-2 - 1.0).abs();
        println!(
            "umagfd {:.9e} G, relative difference to the spec {rel:.1e}",
            u.umagfd()
        );
        assert!(rel < 1e-6, "{rel}");
    }

    #[test]
    fn bad_input_is_named() {
        let d = sample(4, false);
        let mut bytes = d.to_bytes().unwrap();
        let e = PhantomDump::from_bytes(&bytes[..bytes.len() - 3], "f").unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        bytes[28] = 23; // end marker of record 1
        let e = PhantomDump::from_bytes(&bytes, "f").unwrap_err();
        assert!(e.to_string().contains("markers differ: 24 and 23"), "{e}");
        let mut blk = Block::new(3);
        let e = blk.push("x", Values::Real(vec![1.0])).unwrap_err();
        assert!(e.to_string().contains("`x` = 1"), "{e}");
        let e = blk
            .push("a_tag_longer_than_16", Values::Real(vec![1.0; 3]))
            .unwrap_err();
        assert!(e.to_string().contains("a_tag_longer_than_16"), "{e}");
        let x = [[0.0; 3]; 2];
        let h = [0.1, -0.1];
        let m = [1.0, 1.0];
        let s = GasSlices {
            x: &x,
            v: &x,
            h: &h,
            mass: &m,
            itype: None,
            pressure: None,
            alpha: None,
            divv: None,
            mhd: None,
            sinks: None,
            extra: &[],
        };
        let e = GasDump::build(&RunValues::default(), &s).unwrap_err();
        assert!(e.to_string().contains("particle 1: h = -0.1"), "{e}");
        let m2 = [1.0, 2.0];
        let h2 = [0.1, 0.1];
        let e = GasDump::build(
            &RunValues::default(),
            &GasSlices {
                h: &h2,
                mass: &m2,
                ..s
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("particle 1: mass"), "{e}");
    }
}
