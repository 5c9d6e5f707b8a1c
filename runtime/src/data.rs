//! Data blocks: opaque payloads with a size and semantics the runtime honours.
//!
//! - *replicable*: read-only, may be cached in many memories at once (scene blocks);
//! - *movable*: one owner at a time; a transfer moves it (framebuffers);
//! - *mergeable*: like movable, and two blocks of the same class and merge key that meet in
//!   one memory before a job reads them become one (ray queues for the same scene block).

use crate::units::Bytes;
use std::any::Any;
use std::sync::Arc;

pub use crate::ids::{DataClassId, DataId};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Semantics {
    Replicable,
    Movable,
    Mergeable,
    /// Movable, and it stays in the memory it is in: a job reading it runs there, unless its
    /// kind gathers (`JobKind::gathers`). Per-node framebuffers are anchored
    /// (Sec. 5.1: "framebuffers are only allowed to be moved for AdditiveCompose").
    Anchored,
}

impl Semantics {
    /// One owner at a time, updated in place by `JobCtx::replace`.
    pub fn is_movable(self) -> bool {
        matches!(self, Semantics::Movable | Semantics::Anchored)
    }
}

/// What a block holds, shared between memories without copying where they share an address
/// space. Backends that cross address spaces encode it with the class's codec.
pub type Payload = Arc<dyn Any + Send + Sync>;

/// Folds several mergeable payloads (in the given order) into one.
pub type MergeFn = Arc<dyn Fn(Vec<Payload>) -> Payload + Send + Sync>;

#[derive(Clone)]
pub struct DataClass {
    pub name: String,
    pub semantics: Semantics,
    /// Required for [`Semantics::Mergeable`].
    pub merge: Option<MergeFn>,
}

impl std::fmt::Debug for DataClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DataClass").field("name", &self.name).field("semantics", &self.semantics).finish()
    }
}

#[derive(Clone, Debug)]
pub struct DataInfo {
    pub name: String,
    pub class: DataClassId,
    /// Known size, or the estimate for a block a planned job has still to produce.
    pub size: Bytes,
    /// Mergeable blocks with equal class and key merge.
    pub merge_key: u64,
    /// The data set it belongs to, as named in a spec's `holds`.
    pub tag: Option<String>,
}

/// Every block the runtime knows, by id. Ids are never reused.
#[derive(Debug, Default, Clone)]
pub struct DataTable {
    classes: Vec<DataClass>,
    infos: Vec<DataInfo>,
    alive: Vec<bool>,
}

impl DataTable {
    pub fn add_class(&mut self, class: DataClass) -> DataClassId {
        assert!(class.semantics != Semantics::Mergeable || class.merge.is_some(), "mergeable data class `{}` needs a merge function", class.name);
        self.classes.push(class);
        DataClassId(self.classes.len() as u16 - 1)
    }
    pub fn class(&self, c: DataClassId) -> &DataClass {
        &self.classes[c.index()]
    }
    pub fn class_by_name(&self, name: &str) -> Option<DataClassId> {
        self.classes.iter().position(|c| c.name == name).map(|i| DataClassId(i as u16))
    }
    pub fn add(&mut self, info: DataInfo) -> DataId {
        assert!(info.class.index() < self.classes.len(), "data `{}` of unregistered class", info.name);
        self.infos.push(info);
        self.alive.push(true);
        DataId(self.infos.len() as u32 - 1)
    }
    pub fn info(&self, d: DataId) -> &DataInfo {
        &self.infos[d.index()]
    }
    pub fn set_size(&mut self, d: DataId, size: Bytes) {
        self.infos[d.index()].size = size;
    }
    pub fn size(&self, d: DataId) -> Bytes {
        self.infos[d.index()].size
    }
    /// The first replicable input of a job's `inputs`: the block its kernel works on, what
    /// the timing model keys a job's own cost factor by.
    pub fn block_of(&self, inputs: &[DataId]) -> Option<DataId> {
        inputs.iter().copied().find(|&x| self.semantics(x) == Semantics::Replicable)
    }

    pub fn semantics(&self, d: DataId) -> Semantics {
        self.classes[self.infos[d.index()].class.index()].semantics
    }
    pub fn retire(&mut self, d: DataId) {
        self.alive[d.index()] = false;
    }
    pub fn is_alive(&self, d: DataId) -> bool {
        self.alive[d.index()]
    }
    pub fn len(&self) -> usize {
        self.infos.len()
    }
    pub fn is_empty(&self) -> bool {
        self.infos.is_empty()
    }
    /// Blocks of data set `tag`.
    pub fn tagged(&self, tag: &str) -> Vec<DataId> {
        (0..self.infos.len()).filter(|&i| self.infos[i].tag.as_deref() == Some(tag)).map(|i| DataId(i as u32)).collect()
    }
}
