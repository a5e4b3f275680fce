//! The chunk encoder: checks frames against the layouts and the H5MD rules, and encodes
//! their chunks as the datasets' filters (shuffle, then deflate) would, for the H5MD writer
//! and a job's segment writer to store whole.

use super::{
    validate_layouts, validate_meta, Fail, FileMeta, Frame, GroupLayout, Precision, DIM, R,
};

/// Most slots in one chunk of a per-slot dataset.
pub(super) const CHUNK_SLOTS: usize = 16384;

/// Reused buffers for one frame's masked copies, and the chunk encoder.
pub(super) struct Scratch {
    vec64: Vec<[f64; 2]>,
    vec32: Vec<[f32; 2]>,
    scalar: Vec<f64>,
    ids: Vec<i64>,
    pub(super) encoder: ChunkEncoder,
}

impl Scratch {
    fn new(level: u8) -> Self {
        Self {
            vec64: Vec::new(),
            vec32: Vec::new(),
            scalar: Vec::new(),
            ids: Vec::new(),
            encoder: ChunkEncoder::new(level),
        }
    }
}

/// A number stored in a frame's `value` datasets, as its little-endian bytes (the byte
/// order of the datasets' types).
pub(super) trait LeBytes<const N: usize>: Copy {
    fn le(self) -> [u8; N];
}

impl LeBytes<4> for f32 {
    fn le(self) -> [u8; 4] {
        self.to_le_bytes()
    }
}

impl LeBytes<8> for f64 {
    fn le(self) -> [u8; 8] {
        self.to_le_bytes()
    }
}

impl LeBytes<8> for i64 {
    fn le(self) -> [u8; 8] {
        self.to_le_bytes()
    }
}

/// Encodes a frame's chunks as the datasets' filters (shuffle, then deflate) would, so that
/// they are stored whole (`H5Dwrite_chunk`) and HDF5 neither caches nor filters them: the
/// frame writer's work is then the compression alone.
pub(super) struct ChunkEncoder {
    deflate: flate2::Compress,
    shuffled: Vec<u8>,
    out: Vec<u8>,
}

impl ChunkEncoder {
    fn new(level: u8) -> Self {
        Self {
            // The zlib format (header and Adler-32), which the deflate filter stores.
            deflate: flate2::Compress::new(flate2::Compression::new(u32::from(level)), true),
            shuffled: Vec::new(),
            out: Vec::new(),
        }
    }

    /// Encodes one chunk of `len` values: `values`, then `fill` up to `len`. The shuffle
    /// filter's layout is every value's first byte, then every value's second, and so on.
    pub(super) fn encode<T: LeBytes<N>, const N: usize>(
        &mut self,
        values: &[T],
        fill: T,
        len: usize,
    ) -> R<&[u8]> {
        self.shuffled.clear();
        self.shuffled.resize(len * N, 0);
        let all = values
            .iter()
            .copied()
            .chain(std::iter::repeat(fill))
            .take(len);
        for (e, v) in all.enumerate() {
            for (b, byte) in v.le().into_iter().enumerate() {
                self.shuffled[b * len + e] = byte;
            }
        }
        self.deflate.reset();
        self.out.clear();
        // zlib's bound on the stored size (`compressBound`); grown if ever short.
        let n = self.shuffled.len();
        self.out.reserve(n + (n >> 12) + (n >> 14) + (n >> 25) + 13);
        loop {
            let used = usize::try_from(self.deflate.total_in()).expect("chunk fits in memory");
            let status = self
                .deflate
                .compress_vec(
                    &self.shuffled[used..],
                    &mut self.out,
                    flate2::FlushCompress::Finish,
                )
                .map_err(|e| {
                    let e = hdf5::Error::from(format!("cannot deflate a chunk ({e})"));
                    Fail::Hdf5(std::sync::Arc::new(e))
                })?;
            if status == flate2::Status::StreamEnd {
                return Ok(&self.out);
            }
            self.out.reserve(self.out.capacity().max(64));
        }
    }
}

/// One group's shape, all a frame's checks and chunks depend on.
#[derive(Clone, Debug)]
struct GroupShape {
    name: String,
    slots: usize,
    extra: usize,
}

/// Slots per chunk of the per-slot datasets of a group of `slots` slots, and chunks per row.
pub(super) fn chunking(slots: usize) -> (usize, usize) {
    let per_chunk = slots.clamp(1, CHUNK_SLOTS);
    (per_chunk, slots.div_ceil(per_chunk))
}

/// One frame as the file stores it: its step and time, and the encoded chunks of its rows
/// (shuffle, then deflate) in the order the file takes them: group by group, a group's
/// elements as `GroupHandles::elements` of [`h5md`](super::h5md) lists them (id, position,
/// velocity, the extras), an element's chunks by slot.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct EncodedFrame {
    pub(crate) step: i64,
    pub(crate) time: f64,
    /// Stored size of every chunk, in order.
    pub(crate) sizes: Vec<u32>,
    /// The chunks' bytes, one after the other.
    pub(crate) bytes: Vec<u8>,
}

/// Checks frames against the layouts and the H5MD rules, and encodes them as the file stores
/// them: the work shared by [`H5mdWriter`] and a job's segment writer
/// ([`crate::store::frames::segment`]), whose chunks the join stores as they are.
///
/// [`H5mdWriter`]: super::h5md::H5mdWriter
pub(crate) struct FrameEncoder {
    groups: Vec<GroupShape>,
    precision: Precision,
    deflate_level: u8,
    /// Step and time of the last frame encoded (or stored by a join).
    pub(super) last: Option<(i64, f64)>,
    pub(super) scratch: Scratch,
}

impl FrameEncoder {
    /// An encoder for files of `meta` and `layouts`, which it validates.
    pub(crate) fn new(meta: &FileMeta, layouts: &[GroupLayout]) -> R<Self> {
        validate_meta(meta)?;
        validate_layouts(layouts)?;
        Ok(Self {
            groups: layouts
                .iter()
                .map(|l| GroupShape {
                    name: l.name.clone(),
                    slots: l.slots,
                    extra: l.extra.len(),
                })
                .collect(),
            precision: meta.precision,
            deflate_level: meta.deflate_level,
            last: None,
            scratch: Scratch::new(meta.deflate_level),
        })
    }

    /// What makes two files' chunks interchangeable, as bytes: the precision, the deflate
    /// level, the slots per chunk, and per group its slots and extra elements.
    pub(crate) fn storage_key(&self) -> Vec<u8> {
        let mut k = vec![
            match self.precision {
                Precision::F32 => 4,
                Precision::F64 => 8,
            },
            self.deflate_level,
        ];
        let count = |n: usize| u64::try_from(n).expect("a count fits in 64 bits");
        k.extend_from_slice(&count(CHUNK_SLOTS).to_le_bytes());
        k.extend_from_slice(&count(self.groups.len()).to_le_bytes());
        for g in &self.groups {
            k.extend_from_slice(&count(g.slots).to_le_bytes());
            k.extend_from_slice(&count(g.extra).to_le_bytes());
        }
        k
    }

    /// Chunks of one frame: per group, its time-dependent elements (id, position, velocity
    /// and the extras) times its chunks per row.
    pub(crate) fn chunks_per_frame(&self) -> usize {
        self.groups
            .iter()
            .map(|g| (3 + g.extra) * chunking(g.slots).1)
            .sum()
    }

    /// Whether a frame of `step` and `time` may follow the last one.
    pub(crate) fn follows(&self, step: i64, time: f64) -> Result<(), String> {
        if !time.is_finite() {
            return Err(format!("frame time {time} is not finite"));
        }
        if let Some((last_step, last_time)) = self.last {
            if step <= last_step {
                return Err(format!(
                    "frame step {step} does not increase (previous frame: step {last_step})"
                ));
            }
            if time < last_time {
                return Err(format!(
                    "frame time {time} decreases (previous frame: time {last_time})"
                ));
            }
        }
        Ok(())
    }

    /// Marks a frame of `step` and `time` as the last one.
    pub(crate) fn advance(&mut self, step: i64, time: f64) {
        self.last = Some((step, time));
    }

    /// Checks a frame against the layouts and the H5MD rules.
    pub(crate) fn check(&mut self, frame: &Frame) -> Result<(), String> {
        self.follows(frame.step, frame.time)?;
        if frame.groups.len() != self.groups.len() {
            return Err(format!(
                "frame has {} groups, the file has {}",
                frame.groups.len(),
                self.groups.len()
            ));
        }
        for (g, data) in self.groups.iter().zip(&frame.groups) {
            let n = g.slots;
            let lens = [
                ("id", data.id.len()),
                ("position", data.position.len()),
                ("velocity", data.velocity.len()),
            ];
            for (what, len) in lens {
                if len != n {
                    return Err(format!(
                        "group {}: {what} has {len} entries for {n} slots",
                        g.name
                    ));
                }
            }
            if data.extra.len() != g.extra {
                return Err(format!(
                    "group {}: {} extra arrays for {} extra elements",
                    g.name,
                    data.extra.len(),
                    g.extra
                ));
            }
            for (k, values) in data.extra.iter().enumerate() {
                if values.len() != n {
                    return Err(format!(
                        "group {}: extra array {k} has {} entries for {n} slots",
                        g.name,
                        values.len()
                    ));
                }
            }
            let ids = &mut self.scratch.ids;
            ids.clear();
            for (slot, &id) in data.id.iter().enumerate() {
                match id {
                    -1 => {}
                    id if id < 0 => {
                        return Err(format!(
                            "group {}: slot {slot} has id {id} (ids are >= 0, or -1 for an \
                             empty slot)",
                            g.name
                        ));
                    }
                    id => ids.push(id),
                }
            }
            ids.sort_unstable();
            if let Some(&[id, _]) = ids.windows(2).find(|w| w[0] == w[1]) {
                return Err(format!(
                    "group {}: id {id} is in more than one slot",
                    g.name
                ));
            }
        }
        Ok(())
    }

    /// Encodes a frame that passed [`FrameEncoder::check`] into `out`, and marks it as the
    /// last one. A slot of id -1 gets NaN in every element but `id`.
    pub(crate) fn encode(&mut self, frame: &Frame, out: &mut EncodedFrame) -> R<()> {
        out.step = frame.step;
        out.time = frame.time;
        out.sizes.clear();
        out.bytes.clear();
        let s = &mut self.scratch;
        for (g, data) in self.groups.iter().zip(&frame.groups) {
            let (per_chunk, _) = chunking(g.slots);
            let ids = &data.id[..];
            push_row(out, &mut s.encoder, ids, -1, per_chunk)?;
            for values in [&data.position, &data.velocity] {
                match self.precision {
                    Precision::F64 => {
                        masked_into(&mut s.vec64, values, ids, |v| v, [f64::NAN; 2]);
                        push_row(
                            out,
                            &mut s.encoder,
                            s.vec64.as_flattened(),
                            f64::NAN,
                            DIM * per_chunk,
                        )?;
                    }
                    Precision::F32 => {
                        #[allow(clippy::cast_possible_truncation)] // rounding to f32 is the point
                        let narrow = |v: [f64; 2]| [v[0] as f32, v[1] as f32];
                        masked_into(&mut s.vec32, values, ids, narrow, [f32::NAN; 2]);
                        push_row(
                            out,
                            &mut s.encoder,
                            s.vec32.as_flattened(),
                            f32::NAN,
                            DIM * per_chunk,
                        )?;
                    }
                }
            }
            for values in &data.extra {
                masked_into(&mut s.scalar, values, ids, |v| v, f64::NAN);
                push_row(out, &mut s.encoder, &s.scalar, f64::NAN, per_chunk)?;
            }
        }
        self.advance(frame.step, frame.time);
        Ok(())
    }
}

/// Appends the chunks of one row, `values` cut into chunks of `len` values (the last padded
/// with `fill`), each encoded by `encoder`, to `out`.
fn push_row<T: LeBytes<N>, const N: usize>(
    out: &mut EncodedFrame,
    encoder: &mut ChunkEncoder,
    values: &[T],
    fill: T,
    len: usize,
) -> R<()> {
    for part in values.chunks(len) {
        let bytes = encoder.encode(part, fill, len)?;
        let size = u32::try_from(bytes.len())
            .map_err(|_| Fail::Input(format!("a chunk of {} bytes", bytes.len())))?;
        out.sizes.push(size);
        out.bytes.extend_from_slice(bytes);
    }
    Ok(())
}

/// Copies `src` into `out` through `conv`, with `nan` in every slot whose id is -1.
fn masked_into<S: Copy, T: Copy>(
    out: &mut Vec<T>,
    src: &[S],
    ids: &[i64],
    conv: impl Fn(S) -> T,
    nan: T,
) {
    out.clear();
    out.extend(
        src.iter()
            .zip(ids)
            .map(|(&v, &id)| if id == -1 { nan } else { conv(v) }),
    );
}
