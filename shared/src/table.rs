//! The feedforward table: the offline inverse model's output, sampled on a uniform time grid,
//! and its versioned file format.
//!
//! Per sample (one row) the table holds, in this column order,
//!
//! ```text
//! t | yref1..M | dyref1..M | ddyref1..M | uff1..M | q1..N | v1..N | eta1..E
//! ```
//!
//! y_ref and its first two derivatives, the servo-constraint input u_ff, the reference state
//! (q_ref, v_ref) of the model and the internal coordinates η_ref = (η1, η2) of
//! `docs/internal-dynamics.md` (E = 2K: position level first, then velocity level). The
//! feedback needs η_ref (`docs/method.md` §4–§5, feedforward and funnel feedback).
//!
//! # File format (version 1)
//!
//! ```text
//! 8 bytes   magic  "FRTFFTAB"
//! u32 LE    format version (FORMAT_VERSION)
//! u32 LE    header length H in bytes
//! H bytes   header: UTF-8 TOML of TableHeader (human-readable with `head -c`)
//! R·C f64   data, row-major, little endian (R = header.samples, C = header.columns.len())
//! u64 LE    FNV-1a 64 checksum of every byte before it
//! ```
//!
//! Reading refuses a wrong magic, another version, a header that does not parse or whose
//! columns do not match its dimensions, a file of the wrong length (truncated or appended), a
//! checksum mismatch, and (with [`FeedforwardTable::check_identity`]) a table built for another
//! model, reference or horizon than the scenario at hand.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::model::Vector;
use crate::reference::Reference;
use crate::signals::ControlStatus;

/// Version of the file format written by [`FeedforwardTable::write`]; the reader accepts only
/// this one.
pub const FORMAT_VERSION: u32 = 1;
/// First eight bytes of every table file.
pub const MAGIC: [u8; 8] = *b"FRTFFTAB";

/// FNV-1a 64-bit hash: a stable (platform- and version-independent) fingerprint of bytes, used
/// for the model and reference hashes and the file checksum. Not cryptographic: it detects
/// mix-ups and corruption, not tampering.
#[derive(Clone, Copy, Debug)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv64 {
    /// Feeds bytes.
    pub fn bytes(mut self, data: &[u8]) -> Self {
        for &b in data {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self
    }
    /// Feeds the bit pattern of an f64 (so −0.0 ≠ 0.0; NaN payloads count).
    pub fn f64(self, x: f64) -> Self {
        self.bytes(&x.to_le_bytes())
    }
    /// Feeds a string with its length, so that concatenations cannot collide.
    pub fn str(self, s: &str) -> Self {
        self.bytes(&(s.len() as u64).to_le_bytes())
            .bytes(s.as_bytes())
    }
    /// The hash value.
    pub fn finish(self) -> u64 {
        self.0
    }
}

/// What a table was computed for: the controller refuses a table whose identity differs from
/// the one of its scenario. Plant deviations, funnel and gains are not part of it: the
/// feedforward is a function of the nominal model and the reference only, so B-nominal and
/// B-mismatch share one table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableIdentity {
    /// Model kind, `car` or `fivebar`.
    pub model: String,
    /// FNV-1a 64 of the nominal model parameters (hex).
    pub model_hash: String,
    /// FNV-1a 64 of the reference (kind, start, displacement, times; hex).
    pub reference_hash: String,
    /// Time interval covered by the table (s).
    pub horizon: [f64; 2],
}

/// A hash as 16 hex digits, as the identity stores it.
pub(crate) fn hex(h: u64) -> String {
    format!("{h:016x}")
}

/// FNV-1a 64 of a reference: its kind and every number that defines it.
pub fn hash_reference<const M: usize>(r: &Reference<M>) -> u64 {
    let vec = |h: Fnv64, v: &Vector<M>| v.iter().fold(h, |h, &x| h.f64(x));
    match r {
        Reference::Cosine {
            offset,
            amplitude,
            omega,
        } => vec(vec(Fnv64::default().str("cosine"), offset), amplitude)
            .f64(*omega)
            .finish(),
        Reference::RestToRest {
            start,
            displacement,
            t_start,
            t_end,
        } => vec(
            vec(Fnv64::default().str("rest-to-rest"), start),
            displacement,
        )
        .f64(*t_start)
        .f64(*t_end)
        .finish(),
    }
}

/// How the table was computed (informational; not checked on reading). Holds no wall-clock
/// figure, so that generating a table twice gives the same bytes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GeneratorInfo {
    /// Inverse-model method, e.g. `forward-rk4` or `bvp-hermite-simpson`.
    pub method: String,
    /// Boundary conditions of the BVP, e.g. `stable-inversion` (empty for forward integration).
    pub boundary: String,
    /// Largest scaled residual of the solution (see `docs/feedforward.md`).
    pub residual: f64,
    /// Number of mesh nodes (or integration steps).
    pub nodes: u64,
}

/// The header of a table file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableHeader {
    /// File format version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Scenario name the table was generated from (informational).
    pub scenario: String,
    /// What the table is valid for.
    pub identity: TableIdentity,
    /// Sample period of the rows (s).
    pub sample_period: f64,
    /// Number of rows.
    pub samples: u64,
    /// Number of outputs and inputs M.
    pub outputs: u32,
    /// Number of generalized coordinates N.
    pub coordinates: u32,
    /// Number of internal coordinates E = 2K (η1 then η2).
    pub internal: u32,
    /// Column names, see the module docs.
    pub columns: Vec<String>,
    /// How the table was computed.
    pub generator: GeneratorInfo,
}

/// Column layout of a table with M outputs, N coordinates and E internal coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Outputs/inputs M.
    pub m: usize,
    /// Coordinates N.
    pub n: usize,
    /// Internal coordinates E.
    pub e: usize,
}

impl Layout {
    /// Column of t.
    pub const T: usize = 0;
    /// First column of y_ref.
    pub fn y(&self) -> usize {
        1
    }
    /// First column of y_ref'.
    pub fn dy(&self) -> usize {
        1 + self.m
    }
    /// First column of y_ref''.
    pub fn ddy(&self) -> usize {
        1 + 2 * self.m
    }
    /// First column of u_ff.
    pub fn u(&self) -> usize {
        1 + 3 * self.m
    }
    /// First column of q_ref.
    pub fn q(&self) -> usize {
        1 + 4 * self.m
    }
    /// First column of v_ref.
    pub fn v(&self) -> usize {
        1 + 4 * self.m + self.n
    }
    /// First column of η_ref.
    pub fn eta(&self) -> usize {
        1 + 4 * self.m + 2 * self.n
    }
    /// Number of columns.
    pub fn columns(&self) -> usize {
        1 + 4 * self.m + 2 * self.n + self.e
    }
    /// Column names `t, yref1.., dyref1.., ddyref1.., uff1.., q1.., v1.., eta1..`.
    pub fn column_names(&self) -> Vec<String> {
        let mut names = vec!["t".to_string()];
        for (prefix, count) in [
            ("yref", self.m),
            ("dyref", self.m),
            ("ddyref", self.m),
            ("uff", self.m),
            ("q", self.n),
            ("v", self.n),
            ("eta", self.e),
        ] {
            names.extend((1..=count).map(|i| format!("{prefix}{i}")));
        }
        names
    }
}

/// Why a table could not be read or used. Every variant that comes from a file names it.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The file could not be read or written.
    #[error("{}: {io}", file.display())]
    Io {
        /// The table file.
        file: PathBuf,
        /// The underlying error (in the message, not chained: it would print twice).
        io: std::io::Error,
    },
    /// The first bytes are not [`MAGIC`]: not a funnelrt feedforward table.
    #[error("{}: not a funnelrt feedforward table (bad magic bytes)", file.display())]
    BadMagic {
        /// The table file.
        file: PathBuf,
    },
    /// The file has a format version this reader does not know.
    #[error("{}: format version {found}, this build reads only version {FORMAT_VERSION}; regenerate it with `funnelrt feedforward`", file.display())]
    UnsupportedVersion {
        /// The table file.
        file: PathBuf,
        /// The version in the file.
        found: u32,
    },
    /// The file is shorter or longer than its header says.
    #[error("{}: {found} bytes, the header announces {expected} (truncated or appended file)", file.display())]
    WrongLength {
        /// The table file.
        file: PathBuf,
        /// Bytes the header implies.
        expected: u64,
        /// Bytes present.
        found: u64,
    },
    /// The header is not valid TOML of a [`TableHeader`], or inconsistent with itself.
    #[error("{}: bad header: {message}", file.display())]
    BadHeader {
        /// The table file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The checksum does not match the contents: the file is corrupt.
    #[error("{}: checksum mismatch (stored {stored:016x}, computed {computed:016x}): corrupt file", file.display())]
    Corrupt {
        /// The table file.
        file: PathBuf,
        /// Checksum stored in the file.
        stored: u64,
        /// Checksum of the contents.
        computed: u64,
    },
    /// The table was built for another model, reference or horizon.
    #[error("{}: table is for {field} = {table}, the scenario needs {expected}; regenerate it with `funnelrt feedforward`", file.display())]
    Mismatch {
        /// The table file (or `<memory>`).
        file: PathBuf,
        /// Which part of the identity differs.
        field: &'static str,
        /// The table's value.
        table: String,
        /// The scenario's value.
        expected: String,
    },
    /// A number in the table is NaN or infinite.
    #[error("{}: non-finite value {value} in row {row}, column `{column}`", file.display())]
    NonFinite {
        /// The table file.
        file: PathBuf,
        /// Row index.
        row: usize,
        /// Column name.
        column: String,
        /// The value.
        value: f64,
    },
    /// The table's dimensions do not fit the model the caller uses.
    #[error(
        "table has M = {m}, N = {n}, E = {e}; the model needs M = {want_m}, N = {want_n}, E = {want_e}"
    )]
    Dimensions {
        /// Table's M.
        m: usize,
        /// Table's N.
        n: usize,
        /// Table's E.
        e: usize,
        /// Model's M.
        want_m: usize,
        /// Model's N.
        want_n: usize,
        /// Model's E.
        want_e: usize,
    },
}

/// One row of a table in typed form, as the generator produces it and the lookup returns it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TableSample<const N: usize, const M: usize, const E: usize> {
    /// Time (s).
    pub t: f64,
    /// y_ref (m).
    pub y: Vector<M>,
    /// y_ref' (m/s).
    pub dy: Vector<M>,
    /// y_ref'' (m/s²).
    pub ddy: Vector<M>,
    /// Feedforward input u_ff (N or N·m).
    pub u_ff: Vector<M>,
    /// Reference configuration q_ref.
    pub q: Vector<N>,
    /// Reference velocities v_ref.
    pub v: Vector<N>,
    /// Internal coordinates η_ref = (η1, η2).
    pub eta: Vector<E>,
}

impl<const N: usize, const M: usize, const E: usize> Default for TableSample<N, M, E> {
    fn default() -> Self {
        Self {
            t: 0.0,
            y: Vector::zeros(),
            dy: Vector::zeros(),
            ddy: Vector::zeros(),
            u_ff: Vector::zeros(),
            q: Vector::zeros(),
            v: Vector::zeros(),
            eta: Vector::zeros(),
        }
    }
}

/// How a lookup between rows interpolates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Interpolation {
    /// Piecewise linear between the two neighbouring rows (error O(Δ²)).
    #[default]
    Linear,
    /// Catmull–Rom cubic through the four neighbouring rows (error O(Δ³); C¹).
    Cubic,
}

/// The rows and weights of one interpolated lookup: the value of any column at the looked-up
/// time is `Σ weights[k] · row(rows[k])[column]`. Plain data, computed without allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stencil {
    /// Row indices (repeated when fewer than four rows are used).
    pub rows: [usize; 4],
    /// Weights, summing to 1.
    pub weights: [f64; 4],
    /// `OUTSIDE_TABLE` when the time was before the first or after the last row (the lookup
    /// then returns that end row: at rest before and after a rest-to-rest motion).
    pub status: ControlStatus,
}

/// A feedforward table in memory: header plus row-major data. Immutable once built; the
/// controller borrows it for the whole run.
#[derive(Clone, Debug, PartialEq)]
pub struct FeedforwardTable {
    header: TableHeader,
    layout: Layout,
    data: Vec<f64>,
}

impl FeedforwardTable {
    /// Builds a table from typed samples on the uniform grid `t_i = horizon[0] + i · period`.
    ///
    /// # Panics
    /// If the samples are not on that grid (a programming error of the generator).
    pub fn from_samples<const N: usize, const M: usize, const E: usize>(
        scenario: String,
        identity: TableIdentity,
        sample_period: f64,
        generator: GeneratorInfo,
        samples: &[TableSample<N, M, E>],
    ) -> Self {
        let layout = Layout { m: M, n: N, e: E };
        let mut data = Vec::with_capacity(samples.len() * layout.columns());
        for (i, s) in samples.iter().enumerate() {
            let want = identity.horizon[0] + i as f64 * sample_period;
            assert!(
                (s.t - want).abs() <= 1e-9 * sample_period.max(1.0),
                "sample {i} at t = {} is off the grid ({want})",
                s.t
            );
            data.push(s.t);
            for v in [&s.y, &s.dy, &s.ddy, &s.u_ff] {
                data.extend(v.iter());
            }
            data.extend(s.q.iter());
            data.extend(s.v.iter());
            data.extend(s.eta.iter());
        }
        Self {
            header: TableHeader {
                format_version: FORMAT_VERSION,
                scenario,
                identity,
                sample_period,
                samples: samples.len() as u64,
                outputs: M as u32,
                coordinates: N as u32,
                internal: E as u32,
                columns: layout.column_names(),
                generator,
            },
            layout,
            data,
        }
    }

    /// The header.
    pub fn header(&self) -> &TableHeader {
        &self.header
    }

    /// The column layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.header.samples as usize
    }

    /// True for a table without rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row `i` as a slice of `layout().columns()` numbers.
    ///
    /// # Panics
    /// If `i >= len()`.
    pub fn row(&self, i: usize) -> &[f64] {
        let c = self.layout.columns();
        &self.data[i * c..(i + 1) * c]
    }

    /// Time of the first row (s).
    pub fn t0(&self) -> f64 {
        self.header.identity.horizon[0]
    }

    /// Sample period (s).
    pub fn sample_period(&self) -> f64 {
        self.header.sample_period
    }

    /// Checks that the table has the dimensions of an (N, M, E) model.
    pub fn check_dimensions<const N: usize, const M: usize, const E: usize>(
        &self,
    ) -> Result<(), TableError> {
        let l = self.layout;
        if (l.m, l.n, l.e) == (M, N, E) {
            Ok(())
        } else {
            Err(TableError::Dimensions {
                m: l.m,
                n: l.n,
                e: l.e,
                want_m: M,
                want_n: N,
                want_e: E,
            })
        }
    }

    /// The reference state (q, v) of the first row: the plant's
    /// `plant.initial.kind = "feedforward"`.
    ///
    /// # Panics
    /// If the table's n is not `N` (call [`Self::check_dimensions`] once first).
    pub fn initial_state<const N: usize>(&self) -> (Vector<N>, Vector<N>) {
        let l = self.layout;
        assert_eq!(l.n, N, "table dimension checked at setup");
        let row = self.row(0);
        (
            Vector::<N>::from_column_slice(&row[l.q()..l.q() + N]),
            Vector::<N>::from_column_slice(&row[l.v()..l.v() + N]),
        )
    }

    /// Row `i` in typed form. Call [`Self::check_dimensions`] once first.
    ///
    /// # Allocation
    /// None.
    ///
    /// # Panics
    /// If `i >= len()` or the dimensions differ (both programming errors after the check).
    pub fn sample<const N: usize, const M: usize, const E: usize>(
        &self,
        i: usize,
    ) -> TableSample<N, M, E> {
        debug_assert_eq!((self.layout.m, self.layout.n, self.layout.e), (M, N, E));
        let r = self.row(i);
        let l = self.layout;
        TableSample {
            t: r[Layout::T],
            y: Vector::<M>::from_column_slice(&r[l.y()..l.y() + M]),
            dy: Vector::<M>::from_column_slice(&r[l.dy()..l.dy() + M]),
            ddy: Vector::<M>::from_column_slice(&r[l.ddy()..l.ddy() + M]),
            u_ff: Vector::<M>::from_column_slice(&r[l.u()..l.u() + M]),
            q: Vector::<N>::from_column_slice(&r[l.q()..l.q() + N]),
            v: Vector::<N>::from_column_slice(&r[l.v()..l.v() + N]),
            eta: Vector::<E>::from_column_slice(&r[l.eta()..l.eta() + E]),
        }
    }

    /// The stencil for time `t` (s).
    ///
    /// # Allocation
    /// None.
    pub fn stencil(&self, t: f64, interpolation: Interpolation) -> Stencil {
        let last = self.len().saturating_sub(1);
        let s = (t - self.t0()) / self.sample_period();
        let end_row = |row: usize| Stencil {
            rows: [row; 4],
            weights: [1.0, 0.0, 0.0, 0.0],
            status: ControlStatus::OUTSIDE_TABLE,
        };
        // Round-off of t_k + T/2 may land a hair outside: allow 1e-9 of a sample.
        if s.is_nan() || s < -1e-9 {
            return end_row(0);
        }
        if s > last as f64 + 1e-9 {
            return end_row(last);
        }
        let s = s.clamp(0.0, last as f64);
        let i = (s.floor() as usize).min(last.saturating_sub(1));
        let w = s - i as f64;
        let next = (i + 1).min(last);
        match interpolation {
            Interpolation::Linear => Stencil {
                rows: [i, next, i, i],
                weights: [1.0 - w, w, 0.0, 0.0],
                status: ControlStatus::OK,
            },
            Interpolation::Cubic => {
                // Catmull–Rom weights of p(i−1), p(i), p(i+1), p(i+2); ends clamp the index.
                let (w2, w3) = (w * w, w * w * w);
                Stencil {
                    rows: [i.saturating_sub(1), i, next, (i + 2).min(last)],
                    weights: [
                        0.5 * (-w3 + 2.0 * w2 - w),
                        0.5 * (3.0 * w3 - 5.0 * w2 + 2.0),
                        0.5 * (-3.0 * w3 + 4.0 * w2 + w),
                        0.5 * (w3 - w2),
                    ],
                    status: ControlStatus::OK,
                }
            }
        }
    }

    /// Writes the interpolated columns `first .. first + out.len()` of `stencil` into `out`.
    ///
    /// # Allocation
    /// None.
    pub fn columns_at(&self, stencil: &Stencil, first: usize, out: &mut [f64]) {
        let c = self.layout.columns();
        for (j, o) in out.iter_mut().enumerate() {
            *o = stencil
                .rows
                .iter()
                .zip(&stencil.weights)
                .map(|(&r, &w)| w * self.data[r * c + first + j])
                .sum();
        }
    }

    /// u_ff at time `t`, and the lookup status. Call [`Self::check_dimensions`] (or compare
    /// `layout().m` with M) once at setup.
    ///
    /// # Allocation
    /// None.
    pub fn u_ff_at<const M: usize>(
        &self,
        t: f64,
        interpolation: Interpolation,
        out: &mut Vector<M>,
    ) -> ControlStatus {
        debug_assert_eq!(self.layout.m, M);
        let st = self.stencil(t, interpolation);
        self.columns_at(&st, self.layout.u(), out.as_mut_slice());
        st.status
    }

    /// Every column interpolated at time `t` (the feedback's reference: y_ref and derivatives,
    /// q_ref, v_ref, η_ref), and the lookup status. Call [`Self::check_dimensions`] once first.
    ///
    /// # Allocation
    /// None.
    pub fn sample_at<const N: usize, const M: usize, const E: usize>(
        &self,
        t: f64,
        interpolation: Interpolation,
        out: &mut TableSample<N, M, E>,
    ) -> ControlStatus {
        debug_assert_eq!((self.layout.m, self.layout.n, self.layout.e), (M, N, E));
        let st = self.stencil(t, interpolation);
        let l = self.layout;
        let mut t_out = [0.0];
        self.columns_at(&st, Layout::T, &mut t_out);
        out.t = t_out[0];
        self.columns_at(&st, l.y(), out.y.as_mut_slice());
        self.columns_at(&st, l.dy(), out.dy.as_mut_slice());
        self.columns_at(&st, l.ddy(), out.ddy.as_mut_slice());
        self.columns_at(&st, l.u(), out.u_ff.as_mut_slice());
        self.columns_at(&st, l.q(), out.q.as_mut_slice());
        self.columns_at(&st, l.v(), out.v.as_mut_slice());
        self.columns_at(&st, l.eta(), out.eta.as_mut_slice());
        st.status
    }

    /// Refuses a table that was built for another model, reference or horizon than `expected`.
    pub fn check_identity(&self, expected: &TableIdentity, file: &Path) -> Result<(), TableError> {
        let have = &self.header.identity;
        let mismatch = |field, table: String, expected: String| TableError::Mismatch {
            file: file.to_owned(),
            field,
            table,
            expected,
        };
        if have.model != expected.model {
            return Err(mismatch(
                "model",
                have.model.clone(),
                expected.model.clone(),
            ));
        }
        if have.model_hash != expected.model_hash {
            return Err(mismatch(
                "model parameter hash",
                have.model_hash.clone(),
                expected.model_hash.clone(),
            ));
        }
        if have.reference_hash != expected.reference_hash {
            return Err(mismatch(
                "reference hash",
                have.reference_hash.clone(),
                expected.reference_hash.clone(),
            ));
        }
        if have.horizon != expected.horizon {
            return Err(mismatch(
                "horizon",
                format!("{:?}", have.horizon),
                format!("{:?}", expected.horizon),
            ));
        }
        Ok(())
    }

    /// The file contents in format version [`FORMAT_VERSION`].
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = toml::to_string(&self.header).expect("header serializes");
        let mut out = Vec::with_capacity(24 + header.len() + 8 * self.data.len());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        for x in &self.data {
            out.extend_from_slice(&x.to_le_bytes());
        }
        let sum = Fnv64::default().bytes(&out).finish();
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// Parses file contents; `file` is only used in messages. The checks in order: the prefix
    /// (magic, version, header length), the header (TOML; corruption when it does not parse
    /// and the checksum fails), the length and checksum, the header against itself, the data.
    pub fn from_bytes(bytes: &[u8], file: &Path) -> Result<Self, TableError> {
        let header_len = check_prefix(bytes, file)?;
        // The checksum covers the header too: check it before trusting the header.
        let body_end = bytes.len() - 8;
        let stored = u64::from_le_bytes(bytes[body_end..].try_into().expect("8 bytes"));
        let computed = Fnv64::default().bytes(&bytes[..body_end]).finish();
        let corrupt = || TableError::Corrupt {
            file: file.to_owned(),
            stored,
            computed,
        };
        let header = std::str::from_utf8(&bytes[16..16 + header_len])
            .map_err(|e| e.to_string())
            .and_then(|text| toml::from_str::<TableHeader>(text).map_err(|e| e.to_string()));
        let header = match header {
            Ok(h) => h,
            // A header that does not parse in a file whose checksum fails is corruption.
            Err(_) if stored != computed => return Err(corrupt()),
            Err(message) => return Err(bad_header(file, message)),
        };
        let layout = Layout {
            m: header.outputs as usize,
            n: header.coordinates as usize,
            e: header.internal as usize,
        };
        let expected_len =
            16 + header_len as u64 + 8 * layout.columns() as u64 * header.samples + 8;
        if bytes.len() as u64 != expected_len {
            return Err(wrong_length(file, bytes, expected_len));
        }
        if stored != computed {
            return Err(corrupt());
        }
        check_header(&header, &layout, file)?;
        let data = table_data(
            &bytes[16 + header_len..body_end],
            &header,
            layout.columns(),
            file,
        )?;
        Ok(Self {
            header,
            layout,
            data,
        })
    }

    /// Writes the table to `path` (format version [`FORMAT_VERSION`]).
    pub fn write(&self, path: &Path) -> Result<(), TableError> {
        std::fs::write(path, self.to_bytes()).map_err(|io| TableError::Io {
            file: path.to_owned(),
            io,
        })
    }

    /// Reads a table file and checks it against the identity the scenario expects.
    pub fn read(path: &Path, expected: &TableIdentity) -> Result<Self, TableError> {
        let bytes = std::fs::read(path).map_err(|io| TableError::Io {
            file: path.to_owned(),
            io,
        })?;
        let table = Self::from_bytes(&bytes, path)?;
        table.check_identity(expected, path)?;
        Ok(table)
    }

    /// Writes the table as CSV with the header line `t,yref1,..,eta<E>` (full f64 precision).
    pub fn write_csv(&self, path: &Path) -> Result<(), TableError> {
        let io = |io| TableError::Io {
            file: path.to_owned(),
            io,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut w = std::io::BufWriter::new(file);
        writeln!(w, "{}", self.header.columns.join(",")).map_err(io)?;
        for i in 0..self.len() {
            let row = self.row(i);
            for (c, x) in row.iter().enumerate() {
                if c > 0 {
                    w.write_all(b",").map_err(io)?;
                }
                write!(w, "{x:e}").map_err(io)?;
            }
            w.write_all(b"\n").map_err(io)?;
        }
        w.flush().map_err(io)
    }
}

/// The 16-byte prefix: magic, format version, header length; returns the header length once
/// the file is long enough to hold the header and the checksum.
fn check_prefix(bytes: &[u8], file: &Path) -> Result<usize, TableError> {
    // A file that does not start like a table (a text file, however short) is no table: say
    // so, rather than call it truncated.
    if !MAGIC.starts_with(&bytes[..bytes.len().min(MAGIC.len())]) {
        return Err(TableError::BadMagic {
            file: file.to_owned(),
        });
    }
    if bytes.len() < 16 {
        return Err(wrong_length(file, bytes, 16));
    }
    if bytes[..8] != MAGIC {
        return Err(TableError::BadMagic {
            file: file.to_owned(),
        });
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(TableError::UnsupportedVersion {
            file: file.to_owned(),
            found: version,
        });
    }
    let header_len = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes")) as usize;
    if bytes.len() < 16 + header_len + 8 {
        return Err(wrong_length(file, bytes, 16 + header_len as u64 + 8));
    }
    Ok(header_len)
}

/// The header against itself: its format version (the prefix's), its column names (the
/// layout's), its sample period (> 0).
fn check_header(header: &TableHeader, layout: &Layout, file: &Path) -> Result<(), TableError> {
    if header.format_version != FORMAT_VERSION {
        return Err(bad_header(
            file,
            format!(
                "format_version = {} in the header, {FORMAT_VERSION} in the prefix",
                header.format_version
            ),
        ));
    }
    if header.columns != layout.column_names() {
        return Err(bad_header(
            file,
            format!(
                "columns {:?} do not match M = {}, N = {}, E = {}",
                header.columns, layout.m, layout.n, layout.e
            ),
        ));
    }
    if !(header.sample_period.is_finite() && header.sample_period > 0.0) {
        return Err(bad_header(
            file,
            format!("sample_period = {}: allowed > 0 (s)", header.sample_period),
        ));
    }
    Ok(())
}

/// The data block as numbers, every one finite, the t column the uniform grid of the header.
fn table_data(
    block: &[u8],
    header: &TableHeader,
    cols: usize,
    file: &Path,
) -> Result<Vec<f64>, TableError> {
    let data: Vec<f64> = block
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    if let Some(k) = data.iter().position(|x| !x.is_finite()) {
        return Err(TableError::NonFinite {
            file: file.to_owned(),
            row: k / cols,
            column: header.columns[k % cols].clone(),
            value: data[k],
        });
    }
    let times_ok = (0..header.samples as usize).all(|i| {
        let want = header.identity.horizon[0] + i as f64 * header.sample_period;
        (data[i * cols] - want).abs() <= 1e-9 * header.sample_period.max(1.0)
    });
    if !times_ok {
        return Err(bad_header(
            file,
            "the t column is not the uniform grid horizon[0] + i * sample_period".into(),
        ));
    }
    Ok(data)
}

/// The file is not `expected` bytes long.
fn wrong_length(file: &Path, bytes: &[u8], expected: u64) -> TableError {
    TableError::WrongLength {
        file: file.to_owned(),
        expected,
        found: bytes.len() as u64,
    }
}

/// The header is inconsistent: `message` says how.
fn bad_header(file: &Path, message: String) -> TableError {
    TableError::BadHeader {
        file: file.to_owned(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> FeedforwardTable {
        let identity = TableIdentity {
            model: "car".into(),
            model_hash: hex(1),
            reference_hash: hex(2),
            horizon: [0.0, 1.0],
        };
        let samples: Vec<TableSample<2, 1, 2>> = (0..5)
            .map(|i| TableSample {
                t: i as f64 * 0.25,
                u_ff: Vector::<1>::new(i as f64),
                q: Vector::<2>::new(1.0, -(i as f64)),
                eta: Vector::<2>::new(0.5, 0.25),
                ..Default::default()
            })
            .collect();
        FeedforwardTable::from_samples(
            "test".into(),
            identity,
            0.25,
            GeneratorInfo::default(),
            &samples,
        )
    }

    #[test]
    fn a_written_table_reads_back_bitwise_equal() {
        let t = table();
        let back = FeedforwardTable::from_bytes(&t.to_bytes(), Path::new("x")).unwrap();
        assert_eq!(back, t);
        let s: TableSample<2, 1, 2> = back.sample(3);
        assert_eq!(s.t, 0.75);
        assert_eq!(s.u_ff[0], 3.0);
        assert_eq!(s.q[1], -3.0);
        assert_eq!(back.header().columns[0], "t");
        assert_eq!(back.header().columns.last().unwrap(), "eta2");
    }

    #[test]
    fn truncated_corrupt_and_foreign_files_are_refused_with_a_reason() {
        let bytes = table().to_bytes();
        let p = Path::new("t.fft");
        let truncated = FeedforwardTable::from_bytes(&bytes[..bytes.len() - 9], p).unwrap_err();
        assert!(
            matches!(truncated, TableError::WrongLength { .. }),
            "{truncated}"
        );
        let mut flipped = bytes.clone();
        let n = flipped.len();
        flipped[n - 20] ^= 0x10;
        let corrupt = FeedforwardTable::from_bytes(&flipped, p).unwrap_err();
        assert!(matches!(corrupt, TableError::Corrupt { .. }), "{corrupt}");
        let mut header_flip = bytes.clone();
        header_flip[20] ^= 0x01;
        let err = FeedforwardTable::from_bytes(&header_flip, p).unwrap_err();
        assert!(
            matches!(
                err,
                TableError::Corrupt { .. } | TableError::WrongLength { .. }
            ),
            "{err}"
        );
        let mut magic = bytes.clone();
        magic[0] = b'X';
        assert!(matches!(
            FeedforwardTable::from_bytes(&magic, p),
            Err(TableError::BadMagic { .. })
        ));
        // A text file, long or short, is no table (not a truncated one); an empty file or a
        // prefix of the magic is a truncated table.
        for text in [&b"t,yref1,uff1\n0,0,0\n"[..], b"hi\n", b"t"] {
            let err = FeedforwardTable::from_bytes(text, p).unwrap_err();
            assert!(matches!(err, TableError::BadMagic { .. }), "{err}");
            assert!(err.to_string().contains("not a funnelrt feedforward table"));
        }
        for short in [&b""[..], &MAGIC[..3], &bytes[..12]] {
            let err = FeedforwardTable::from_bytes(short, p).unwrap_err();
            assert!(matches!(err, TableError::WrongLength { .. }), "{err}");
        }
        // A NaN written with a valid checksum is still refused.
        let mut nan = table();
        let c = nan.layout.columns();
        nan.data[2 * c + nan.layout.u()] = f64::NAN;
        let err = FeedforwardTable::from_bytes(&nan.to_bytes(), p).unwrap_err();
        assert!(
            matches!(&err, TableError::NonFinite { row: 2, column, .. } if column == "uff1"),
            "{err}"
        );
        let mut version = bytes.clone();
        version[8] = 9;
        assert!(matches!(
            FeedforwardTable::from_bytes(&version, p),
            Err(TableError::UnsupportedVersion { found: 9, .. })
        ));
    }

    #[test]
    fn lookups_interpolate_between_rows_and_flag_times_outside_the_table() {
        let t = table();
        let mut u = Vector::<1>::zeros();
        // u_ff = 4 t on the grid: both interpolations are exact for a straight line.
        for interp in [Interpolation::Linear, Interpolation::Cubic] {
            assert_eq!(t.u_ff_at(0.3, interp, &mut u), ControlStatus::OK);
            assert!((u[0] - 1.2).abs() < 1e-12, "{interp:?}: {}", u[0]);
            assert_eq!(t.u_ff_at(1.0, interp, &mut u), ControlStatus::OK);
            assert!((u[0] - 4.0).abs() < 1e-12);
        }
        assert_eq!(
            t.u_ff_at(-0.01, Interpolation::Linear, &mut u),
            ControlStatus::OUTSIDE_TABLE
        );
        assert_eq!(u[0], 0.0, "before the table: the first row");
        assert_eq!(
            t.u_ff_at(1.5, Interpolation::Cubic, &mut u),
            ControlStatus::OUTSIDE_TABLE
        );
        assert_eq!(u[0], 4.0, "after the table: the last row");
        let mut s = TableSample::<2, 1, 2>::default();
        t.sample_at(0.625, Interpolation::Linear, &mut s);
        assert!((s.t - 0.625).abs() < 1e-15 && (s.q[1] + 2.5).abs() < 1e-12);
        assert_eq!(s.eta, Vector::<2>::new(0.5, 0.25));
    }

    #[test]
    fn a_table_for_another_reference_is_refused_naming_the_field() {
        let t = table();
        let mut other = t.header().identity.clone();
        other.reference_hash = hex(3);
        let err = t.check_identity(&other, Path::new("t.fft")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("reference hash"), "{msg}");
        assert!(t.check_dimensions::<2, 1, 2>().is_ok());
        assert!(t.check_dimensions::<5, 2, 2>().is_err());
    }
}
