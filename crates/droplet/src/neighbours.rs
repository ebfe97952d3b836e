//! Neighbour lists recorded by the density pass, by slot: one block of lists per chunk of
//! `CHUNK` slots (the rayon task of the passes), fluid and boundary neighbours apart. The
//! engine writes them; solvers and surface methods read them through [`NeighbourLists`].

/// Particles per chunk of the neighbour lists, and the minimum per rayon task.
pub(crate) const CHUNK: usize = 512;

/// Neighbour lists of the particles of one chunk: the neighbours of the chunk's `k`-th
/// particle are `slots[starts[k]..starts[k + 1]]` (slot indices, itself included).
#[derive(Clone, Debug, Default)]
pub(crate) struct ChunkNeighbours {
    pub(crate) starts: Vec<u32>,
    pub(crate) slots: Vec<u32>,
    /// Boundary particles within the support radius, the same way (empty without
    /// boundary particles).
    pub(crate) boundary_starts: Vec<u32>,
    pub(crate) boundary_slots: Vec<u32>,
}

/// The neighbour lists of the last density pass, by slot (each list includes the
/// particle itself, in slot order).
#[derive(Clone, Copy)]
pub struct NeighbourLists<'a> {
    chunks: &'a [ChunkNeighbours],
}

impl<'a> NeighbourLists<'a> {
    /// The lists of `chunks` (one per `CHUNK` slots).
    pub(crate) fn new(chunks: &'a [ChunkNeighbours]) -> Self {
        Self { chunks }
    }

    /// Slots of the neighbours of `slot` (within the support radius, itself included).
    #[inline]
    pub fn of(&self, slot: usize) -> &'a [u32] {
        let c = &self.chunks[slot / CHUNK];
        let k = slot % CHUNK;
        &c.slots[c.starts[k] as usize..c.starts[k + 1] as usize]
    }

    /// Boundary-particle slots within the support radius of fluid slot `slot` (empty
    /// without boundary particles).
    #[inline]
    pub fn boundary_of(&self, slot: usize) -> &'a [u32] {
        let c = &self.chunks[slot / CHUNK];
        if c.boundary_starts.is_empty() {
            return &[];
        }
        let k = slot % CHUNK;
        &c.boundary_slots[c.boundary_starts[k] as usize..c.boundary_starts[k + 1] as usize]
    }

    /// The lists' chunks (for passes that keep data aligned with the lists).
    pub(crate) fn chunks(&self) -> &'a [ChunkNeighbours] {
        self.chunks
    }

    /// Slots of the neighbours of `slot` without `slot` itself.
    #[inline]
    pub fn others(self, slot: usize) -> impl Iterator<Item = usize> + 'a {
        self.of(slot)
            .iter()
            .map(|&j| j as usize)
            .filter(move |&j| j != slot)
    }
}
