//! Backends and schedulers by name. Every name is registered once: a second registration of
//! a name is refused with both origins named, so a plugin cannot silently replace a
//! backend.

use crate::backend::{Availability, Backend, MemoryProps, Role};
use crate::kernel::KernelFormat;
use crate::sched::{SchedOptions, Scheduler, SchedulerFactory};
use std::collections::BTreeMap;
use std::sync::Arc;

/// A name registered twice.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} is registered twice: by {first} and by {second}; build or load only one of them")]
pub struct RegistryError {
    /// `compute backend `cpu``, `backend `disk``, `scheduler `gmb``.
    pub what: String,
    pub first: String,
    pub second: String,
}

struct Entry {
    backend: Arc<dyn Backend>,
    origin: String,
}

/// What the registry knows of one offered name.
#[derive(Clone)]
enum Offer {
    /// Offered by `backends[i]`.
    Live { backend: usize, props: MemoryProps, formats: Vec<KernelFormat> },
    /// Known by name only (not in this build): the virtual clock simulates it.
    Known { note: String, origin: String, props: MemoryProps, formats: Vec<KernelFormat> },
}

/// Backends and schedulers by name.
#[derive(Default)]
pub struct Registry {
    backends: Vec<Entry>,
    offers: BTreeMap<(Role, String), Offer>,
    schedulers: BTreeMap<String, (String, String, SchedulerFactory)>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("backends", &self.backends.iter().map(|e| e.backend.name().to_string()).collect::<Vec<_>>())
            .field("offers", &self.offers.keys().collect::<Vec<_>>())
            .field("schedulers", &self.schedulers.keys().collect::<Vec<_>>())
            .finish()
    }
}

impl Registry {
    /// A registry with this crate's schedulers and no backends.
    pub fn new() -> Registry {
        let mut r = Registry::default();
        for (name, description, factory) in crate::sched::builtins() {
            r.add_scheduler("kairos-runtime", name, description, factory).expect("the runtime's schedulers have distinct names");
        }
        r
    }

    fn origin_of(&self, o: &Offer) -> String {
        match o {
            Offer::Live { backend, .. } => self.backends[*backend].origin.clone(),
            Offer::Known { origin, .. } => origin.clone(),
        }
    }

    fn check_free(&self, role: Role, name: &str, origin: &str) -> Result<(), RegistryError> {
        match self.offers.get(&(role, name.to_string())) {
            Some(o) => Err(RegistryError { what: format!("{} backend `{name}`", role.word()), first: self.origin_of(o), second: origin.into() }),
            None => Ok(()),
        }
    }

    /// Registers a backend and everything it offers; `origin` says where it comes from (its
    /// crate, or the library it was loaded from). Nothing is registered when any name is
    /// taken.
    pub fn add(&mut self, origin: &str, b: Arc<dyn Backend>) -> Result<(), RegistryError> {
        if let Some(e) = self.backends.iter().find(|e| e.backend.name() == b.name()) {
            return Err(RegistryError { what: format!("backend `{}`", b.name()), first: e.origin.clone(), second: origin.into() });
        }
        let offers = b.offers();
        let names: Vec<(Role, String)> = offers
            .memories
            .iter()
            .map(|m| (Role::Memory, m.0.clone()))
            .chain(offers.computes.iter().map(|c| (Role::Compute, c.0.clone())))
            .chain(offers.channels.iter().map(|c| (Role::Channel, c.clone())))
            .collect();
        for (i, (role, name)) in names.iter().enumerate() {
            self.check_free(*role, name, origin)?;
            if names[..i].contains(&(*role, name.clone())) {
                return Err(RegistryError { what: format!("{} backend `{name}`", role.word()), first: origin.into(), second: origin.into() });
            }
        }
        let backend = self.backends.len();
        for (name, props) in offers.memories {
            self.offers.insert((Role::Memory, name), Offer::Live { backend, props, formats: vec![] });
        }
        for (name, formats) in offers.computes {
            self.offers.insert((Role::Compute, name), Offer::Live { backend, props: MemoryProps::default(), formats });
        }
        for name in offers.channels {
            self.offers.insert((Role::Channel, name), Offer::Live { backend, props: MemoryProps::default(), formats: vec![] });
        }
        self.backends.push(Entry { backend: b, origin: origin.into() });
        Ok(())
    }

    /// Names a backend this build does not contain, so specs that use it still check and
    /// simulate; `note` says what it is. A known memory is a device's own memory and a
    /// known compute backend runs no kernel (see [`add_known_memory`](Self::add_known_memory)
    /// and [`add_known_compute`](Self::add_known_compute)).
    pub fn add_known(&mut self, role: Role, name: &str, note: &str) -> Result<(), RegistryError> {
        self.known(role, name, note, MemoryProps::DEVICE, vec![])
    }
    pub fn add_known_memory(&mut self, name: &str, props: MemoryProps, note: &str) -> Result<(), RegistryError> {
        self.known(Role::Memory, name, note, props, vec![])
    }
    /// A compute backend known by name whose devices the virtual clock lets run kernels of
    /// `formats` (it runs their host kernels).
    pub fn add_known_compute(&mut self, name: &str, formats: &[KernelFormat], note: &str) -> Result<(), RegistryError> {
        self.known(Role::Compute, name, note, MemoryProps::default(), formats.to_vec())
    }
    fn known(&mut self, role: Role, name: &str, note: &str, props: MemoryProps, formats: Vec<KernelFormat>) -> Result<(), RegistryError> {
        let origin = format!("a known name ({note})");
        self.check_free(role, name, &origin)?;
        self.offers.insert((role, name.into()), Offer::Known { note: note.into(), origin, props, formats });
        Ok(())
    }

    pub fn add_scheduler(&mut self, origin: &str, name: &str, description: &str, f: SchedulerFactory) -> Result<(), RegistryError> {
        if let Some((_, first, _)) = self.schedulers.get(name) {
            return Err(RegistryError { what: format!("scheduler `{name}`"), first: first.clone(), second: origin.into() });
        }
        self.schedulers.insert(name.into(), (description.into(), origin.into(), f));
        Ok(())
    }

    pub fn availability(&self, role: Role, name: &str) -> Availability {
        match self.offers.get(&(role, name.to_string())) {
            Some(Offer::Live { .. }) => Availability::Live,
            Some(Offer::Known { note, .. }) => Availability::Known(note.clone()),
            None => Availability::Unknown,
        }
    }

    /// `""` for a live backend, else a note for summaries.
    pub fn availability_note(&self, role: Role, name: &str) -> String {
        match self.availability(role, name) {
            Availability::Live => String::new(),
            Availability::Known(n) => format!("  [not in this build: {n}; virtual clock only]"),
            Availability::Unknown => "  [unknown]".into(),
        }
    }

    /// Every name offered for `role`, live or known.
    pub fn names(&self, role: Role) -> Vec<String> {
        self.offers.keys().filter(|k| k.0 == role).map(|k| k.1.clone()).collect()
    }

    /// The backend that offers `name` for `role`, where it is in this build.
    pub fn backend_for(&self, role: Role, name: &str) -> Option<&Arc<dyn Backend>> {
        match self.offers.get(&(role, name.to_string()))? {
            Offer::Live { backend, .. } => Some(&self.backends[*backend].backend),
            Offer::Known { .. } => None,
        }
    }

    /// A backend by its own name.
    pub fn backend(&self, name: &str) -> Option<&Arc<dyn Backend>> {
        self.backends.iter().map(|e| &e.backend).find(|b| b.name() == name)
    }

    /// Whether a spec may give options to `name`: a backend in this build, or a name known
    /// for any role.
    pub fn takes_options(&self, name: &str) -> bool {
        self.backend(name).is_some() || self.offers.iter().any(|(k, o)| k.1 == name && matches!(o, Offer::Known { .. }))
    }

    /// Backend names that take options, for error messages.
    pub fn option_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.backends.iter().map(|e| e.backend.name().to_string()).collect();
        v.extend(self.offers.iter().filter(|(_, o)| matches!(o, Offer::Known { .. })).map(|(k, _)| k.1.clone()));
        v.sort();
        v.dedup();
        v
    }

    /// What memory kind `name` is; `None` where no backend offers it.
    pub fn memory_props(&self, name: &str) -> Option<MemoryProps> {
        match self.offers.get(&(Role::Memory, name.to_string()))? {
            Offer::Live { props, .. } | Offer::Known { props, .. } => Some(*props),
        }
    }

    /// The kernel formats devices of compute backend `name` run, preferred first (empty
    /// where none, or where it is unknown).
    pub fn compute_formats(&self, name: &str) -> &[KernelFormat] {
        match self.offers.get(&(Role::Compute, name.to_string())) {
            Some(Offer::Live { formats, .. } | Offer::Known { formats, .. }) => formats,
            None => &[],
        }
    }

    pub fn scheduler(&self, name: &str, opts: &SchedOptions) -> Option<Box<dyn Scheduler>> {
        self.schedulers.get(name).map(|(_, _, f)| f(opts))
    }
    /// One line per scheduler: `--scheduler help`.
    pub fn scheduler_help(&self) -> String {
        self.schedulers.iter().map(|(n, (d, _, _))| format!("  {n:<22} {d}\n")).collect()
    }

    /// Each backend, what it offers and where it comes from, then the names known but not
    /// built: `kairos spec backends`.
    pub fn backend_help(&self) -> String {
        let mut s = String::new();
        for (i, e) in self.backends.iter().enumerate() {
            s.push_str(&format!("  {:<8} {}  ({})\n", e.backend.name(), e.backend.describe(), e.origin));
            for ((role, name), o) in &self.offers {
                let Offer::Live { backend, props, formats } = o else { continue };
                if *backend != i {
                    continue;
                }
                let what = match role {
                    Role::Memory => describe_props(*props),
                    Role::Compute => format!("runs {}", formats.iter().map(|f| f.name()).collect::<Vec<_>>().join(", ")),
                    Role::Channel => String::new(),
                };
                s.push_str(&format!("      {:<8} {name:<10} {what}\n", role.word()));
            }
        }
        for ((role, name), o) in &self.offers {
            if let Offer::Known { note, .. } = o {
                s.push_str(&format!("  {:<8} {:<8} {name:<10} not in this build: {note}; virtual clock only\n", "-", role.word()));
            }
        }
        s
    }
}

fn describe_props(p: MemoryProps) -> String {
    let mut v = Vec::new();
    if p.host_visible {
        v.push("host-visible");
    }
    if p.file_backed {
        v.push("file-backed");
    }
    if v.is_empty() {
        v.push("device memory");
    }
    v.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::{BackendError, NodeBackend, NodeInfo, Offers};

    struct Fake(&'static str, Offers);
    impl Backend for Fake {
        fn name(&self) -> &str {
            self.0
        }
        fn describe(&self) -> &str {
            "a test backend"
        }
        fn offers(&self) -> Offers {
            self.1.clone()
        }
        fn open(&self, _: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError> {
            Err(BackendError::new(self.0, "not opened in this test"))
        }
    }

    fn offers(mem: &str, compute: &str) -> Offers {
        Offers { memories: vec![(mem.into(), MemoryProps::HOST)], computes: vec![(compute.into(), vec![KernelFormat::HOST])], channels: vec![] }
    }

    #[test]
    fn a_name_registered_twice_is_refused_with_both_origins() {
        let mut r = Registry::new();
        r.add("crate-a", Arc::new(Fake("a", offers("ram", "cpu")))).unwrap();
        let e = r.add("crate-b", Arc::new(Fake("b", offers("vram", "cpu")))).unwrap_err();
        assert_eq!(e.what, "compute backend `cpu`");
        assert!(e.to_string().contains("crate-a") && e.to_string().contains("crate-b"), "{e}");
        // Nothing of the refused backend was kept.
        assert_eq!(r.availability(Role::Memory, "vram"), Availability::Unknown);
        assert!(r.backend("b").is_none());
        let e = r.add("crate-c", Arc::new(Fake("a", offers("x", "y")))).unwrap_err();
        assert_eq!(e.what, "backend `a`");
        let e = r.add_known(Role::Memory, "ram", "a simulated memory").unwrap_err();
        assert_eq!(e.first, "crate-a");
        let e = r.add_scheduler("crate-d", "gmb", "another", |_: &SchedOptions| unreachable!()).unwrap_err();
        assert_eq!(e.what, "scheduler `gmb`");
    }

    #[test]
    fn offers_carry_props_and_formats() {
        let mut r = Registry::new();
        r.add("crate-a", Arc::new(Fake("a", offers("ram", "cpu")))).unwrap();
        r.add_known(Role::Memory, "gpu", "GPU memory").unwrap();
        assert_eq!(r.memory_props("ram"), Some(MemoryProps::HOST));
        assert_eq!(r.memory_props("gpu"), Some(MemoryProps::DEVICE));
        assert_eq!(r.compute_formats("cpu"), [KernelFormat::HOST]);
        assert!(r.compute_formats("wgpu").is_empty());
        assert!(r.backend_for(Role::Compute, "cpu").is_some() && r.backend_for(Role::Memory, "gpu").is_none());
        assert!(r.takes_options("a") && r.takes_options("gpu") && !r.takes_options("b"));
        assert!(r.backend_help().contains("runs host"));
    }
}
