//! The ids of the runtime's tables: memories, channels, compute devices, links and device
//! classes of the DCG; data blocks and classes; jobs and job kinds. Each indexes a `Vec`.

macro_rules! id {
    ($(#[$m:meta])* $name:ident, $ty:ty) => {
        $(#[$m])*
        #[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Debug, Default)]
        pub struct $name(pub $ty);
        impl $name {
            pub fn index(self) -> usize {
                self.0 as usize
            }
        }
    };
}

id!(
    /// A memory device.
    MemId, u32
);
id!(
    /// A channel (directed edge of the DCG).
    ChanId, u32
);
id!(
    /// A compute device.
    DevId, u32
);
id!(
    /// A resource shared by several channels (one direction of a NIC).
    LinkId, u32
);
id!(
    /// A device class: devices of one class share timing constants.
    ClassId, u16
);
id!(
    /// A data block.
    DataId, u32
);
id!(
    /// A class of data registered by the app.
    DataClassId, u16
);
id!(
    /// A job kind registered by the app.
    KindId, u16
);
id!(
    /// A job. Ids are never reused.
    JobId, u64
);
