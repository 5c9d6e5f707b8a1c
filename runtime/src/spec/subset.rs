//! A cluster cut down to some of its nodes, for experiments that add nodes one by one
//! (Fig. 8: A, 2A, ..., 4A+B+C+D+R).

use super::ClusterSpec;
use std::collections::HashMap;

impl ClusterSpec {
    /// The cluster with only the nodes named in `keep` (in the spec's order), their memories,
    /// devices, the channels between what is kept and the links those use.
    pub fn subset(&self, keep: &[String]) -> Result<ClusterSpec, String> {
        let mut node_map = HashMap::new();
        let mut nodes = Vec::new();
        for (i, n) in self.nodes.iter().enumerate() {
            if keep.contains(&n.name) {
                node_map.insert(i, nodes.len());
                nodes.push(n.clone());
            }
        }
        if let Some(missing) = keep.iter().find(|k| !self.nodes.iter().any(|n| &&n.name == k)) {
            let names: Vec<&str> = self.nodes.iter().map(|n| n.name.as_str()).collect();
            return Err(format!("cluster `{}` has no node `{missing}`; it has {}", self.name, names.join(", ")));
        }
        let mut mem_map = HashMap::new();
        let mut memories = Vec::new();
        for (i, m) in self.memories.iter().enumerate() {
            if let Some(&n) = node_map.get(&m.node) {
                mem_map.insert(i, memories.len());
                let mut m = m.clone();
                m.node = n;
                memories.push(m);
            }
        }
        let computes = self
            .computes
            .iter()
            .filter_map(|c| {
                let mut c = c.clone();
                c.node = *node_map.get(&c.node)?;
                c.memory = *mem_map.get(&c.memory)?;
                Some(c)
            })
            .collect();
        let mut link_map = HashMap::new();
        let mut links = Vec::new();
        let mut channels = Vec::new();
        for ch in &self.channels {
            let (Some(&from), Some(&to)) = (mem_map.get(&ch.from), mem_map.get(&ch.to)) else { continue };
            let mut ch = ch.clone();
            (ch.from, ch.to) = (from, to);
            for l in &mut ch.links {
                *l = *link_map.entry(*l).or_insert_with(|| {
                    links.push(self.links[*l].clone());
                    links.len() - 1
                });
            }
            channels.push(ch);
        }
        Ok(ClusterSpec { name: format!("{}[{}]", self.name, keep.join("+")), nodes, memories, computes, channels, links, ..self.clone() })
    }
}

#[cfg(test)]
mod tests {
    use crate::registry::Registry;
    use crate::spec::ClusterSpec;
    use std::path::PathBuf;

    fn fig7() -> ClusterSpec {
        let mut r = Registry::new();
        for (role, name) in [
            (crate::backend::Role::Compute, "cpu"),
            (crate::backend::Role::Compute, "wgpu"),
            (crate::backend::Role::Memory, "host"),
            (crate::backend::Role::Memory, "gpu"),
            (crate::backend::Role::Memory, "disk"),
            (crate::backend::Role::Channel, "copy"),
            (crate::backend::Role::Channel, "pcie"),
            (crate::backend::Role::Channel, "disk"),
            (crate::backend::Role::Channel, "tcp"),
        ] {
            r.add_known(role, name, "test").unwrap();
        }
        ClusterSpec::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../specs/clusters/hpg17-fig7.toml"), &r).unwrap()
    }

    #[test]
    fn a_subset_keeps_its_nodes_devices_and_the_channels_between_them() {
        let full = fig7();
        let two = full.subset(&["A1".into(), "B".into()]).unwrap();
        assert_eq!(two.nodes.iter().map(|n| n.name.as_str()).collect::<Vec<_>>(), ["A1", "B"]);
        assert!(two.computes.iter().all(|c| c.name.starts_with("A1.") || c.name.starts_with("B.")));
        assert!(two.computes.iter().all(|c| two.memories[c.memory].node == c.node));
        for ch in &two.channels {
            assert!(ch.from < two.memories.len() && ch.to < two.memories.len() && ch.links.iter().all(|&l| l < two.links.len()));
        }
        // The network between the two survives, the rest of it does not.
        assert!(two.channels.iter().any(|c| c.kind == "tcp"));
        assert!(two.channels.len() < full.channels.len() && !two.links.is_empty());
        let dcg = crate::dcg::Dcg::from_spec(&two);
        assert_eq!(dcg.computes().len(), two.computes.len());
        assert!(full.subset(&["Z".into()]).unwrap_err().contains("no node `Z`"));
    }
}
