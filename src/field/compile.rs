//! Compiling a graph: the nodes reachable from the outputs in topological order (inputs
//! first, missing inputs and cycles as errors), each node built once, VDB files opened once
//! per path however many nodes name them.

use super::spec::GraphSpec;
use super::vdb::Loader;
use super::{Field, NodeEntry, Op};
use crate::bbox::Interval;
use crate::vdb::Precision;
use anyhow::{Result, bail};
use std::collections::HashMap;
use std::path::Path;

/// The longest chain of inputs a graph may have: evaluation recurses along it, and a thread's
/// stack must hold that.
pub const MAX_DEPTH: usize = 256;

/// Outputs beyond the density's: (the scene key that names it, the node).
pub type Outputs<'s> = [(&'s str, &'s str)];

impl GraphSpec {
    /// The density's output, then `extra`.
    fn outputs<'s>(&'s self, extra: &Outputs<'s>) -> Vec<(&'s str, &'s str)> {
        std::iter::once(("density.output", self.output.as_str()))
            .chain(extra.iter().copied())
            .collect()
    }

    /// Every check that needs no file: the graph's shape (the outputs exist, every input
    /// names a node, no cycles, at most `MAX_DEPTH` nodes deep) and the keys of every node
    /// that an output reaches; `extra` as for [`Field::compile_with`].
    pub fn validate(&self, extra: &Outputs) -> Result<()> {
        let mut depth: HashMap<&str, usize> = HashMap::new();
        for name in topological_order(self, &self.outputs(extra))? {
            let node = &self.nodes[name];
            let d = 1 + node.inputs().iter().map(|i| depth[i]).max().unwrap_or(0);
            if d > MAX_DEPTH {
                bail!(
                    "density node '{name}' ends a chain of {d} nodes; \
                     a density graph may be at most {MAX_DEPTH} nodes deep"
                );
            }
            depth.insert(name, d);
            node.validate(name)?;
        }
        Ok(())
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Mark {
    Visiting,
    Done,
}

/// Orders the nodes reachable from the outputs (`(key, node)`: the scene key that names each)
/// so that inputs come first; finds missing outputs and inputs, and cycles.
fn topological_order<'s>(spec: &'s GraphSpec, outputs: &[(&str, &'s str)]) -> Result<Vec<&'s str>> {
    let mut marks: HashMap<&str, Mark> = HashMap::new();
    let mut order = Vec::new();
    for &(key, output) in outputs {
        if !spec.nodes.contains_key(output) {
            let names: Vec<&str> = spec.nodes.keys().map(String::as_str).collect();
            bail!(
                "{key} names node '{output}', which does not exist (density nodes: {})",
                names.join(", ")
            );
        }
        if !marks.contains_key(output) {
            visit(spec, output, &mut marks, &mut order)?;
        }
    }
    Ok(order)
}

/// Depth-first from `output`, iteratively: a stack of (node, index of the next input).
fn visit<'s>(
    spec: &'s GraphSpec,
    output: &'s str,
    marks: &mut HashMap<&'s str, Mark>,
    order: &mut Vec<&'s str>,
) -> Result<()> {
    let mut stack: Vec<(&str, usize)> = vec![(output, 0)];
    marks.insert(output, Mark::Visiting);
    while let Some((name, next)) = stack.pop() {
        let inputs = spec.nodes[name].inputs();
        if next == inputs.len() {
            marks.insert(name, Mark::Done);
            order.push(name);
            continue;
        }
        stack.push((name, next + 1));
        let input = inputs[next];
        if !spec.nodes.contains_key(input) {
            bail!("density node '{name}': input '{input}' is not a node");
        }
        match marks.get(input) {
            Some(Mark::Visiting) => {
                let mut cycle: Vec<&str> = stack
                    .iter()
                    .map(|(n, _)| *n)
                    .skip_while(|n| *n != input)
                    .collect();
                cycle.push(input);
                bail!("density graph has a cycle: {}", cycle.join(" -> "));
            }
            Some(Mark::Done) => {}
            None => {
                marks.insert(input, Mark::Visiting);
                stack.push((input, 0));
            }
        }
    }
    Ok(())
}

impl Field {
    /// Compiles a graph's density; `base` is the directory that relative `file` paths start
    /// from. Grids are held at full precision.
    pub fn compile(spec: &GraphSpec, base: &Path) -> Result<Field> {
        Field::compile_with(spec, base, &[], Precision::Full, 1)
    }

    /// Compiles the nodes that the density and the `extra` outputs reach (other values the
    /// medium reads from the same graph: emission's temperature); output `k` of the field is
    /// `extra[k - 1]`. Only the grids those nodes name are read, float grids held at
    /// `precision` in a render of `spp` samples per pixel ([`Precision::resolve`]; a grid
    /// feeds the density alone where no extra output reaches it).
    pub fn compile_with(
        spec: &GraphSpec,
        base: &Path,
        extra: &Outputs,
        precision: Precision,
        spp: u32,
    ) -> Result<Field> {
        spec.validate(extra)?;
        let outputs = spec.outputs(extra);
        let order = topological_order(spec, &outputs)?;
        let beside: std::collections::HashSet<&str> = topological_order(spec, &outputs[1..])?
            .into_iter()
            .collect();
        let mut index: HashMap<&str, usize> = HashMap::new();
        let vdb_nodes = order.iter().filter_map(|name| match &spec.nodes[*name] {
            super::spec::NodeSpec::Vdb(s) => Some((s, !beside.contains(name))),
            _ => None,
        });
        let mut loader = Loader::new(base, precision, spp, vdb_nodes);
        let mut field = Field {
            nodes: Vec::new(),
            outputs: Vec::new(),
            grids: Vec::new(),
            finest_voxel: None,
            displacements: 0,
        };
        for name in order {
            let node_spec = &spec.nodes[name];
            let inputs: Vec<usize> = node_spec.inputs().iter().map(|i| index[i]).collect();
            let op = node_spec.compile(name, &inputs, &mut loader)?;
            let support = super::node_support(&field, &op);
            index.insert(name, field.nodes.len());
            field.nodes.push(NodeEntry {
                name: name.to_string(),
                op,
                support,
                shared: false,
            });
        }
        field.outputs = outputs.iter().map(|(_, name)| index[name]).collect();
        field.share();
        (field.grids, field.finest_voxel) = loader.finish();
        // Sums and differences learn their later inputs' range over the medium's box, where
        // a map above them may skip those inputs (`arith::Map`).
        let b = field.support();
        if b.is_finite() {
            let rests: Vec<Option<Interval>> = (field.nodes.iter())
                .map(|n| match &n.op {
                    Op::Fold(f) => f.rest_range(&field, &b),
                    _ => None,
                })
                .collect();
            for (n, rest) in field.nodes.iter_mut().zip(rests) {
                if let Op::Fold(f) = &mut n.op {
                    f.rest = rest.map(|r| (b, r));
                }
            }
        }
        Ok(field)
    }

    /// Marks what a lookup of all outputs would evaluate more than once at one point: nodes
    /// read by several parents or outputs, and warps of one displacement noise (same
    /// frequency, octaves, lacunarity, gain and seed; amplitudes may differ), which then
    /// share it.
    fn share(&mut self) {
        let mut readers = vec![0u32; self.nodes.len()];
        for i in (0..self.nodes.len()).flat_map(|i| self.inputs_of(i)) {
            readers[i] += 1;
        }
        for &o in &self.outputs {
            readers[o] += 1;
        }
        let mut keys = Vec::new();
        for (n, r) in self.nodes.iter_mut().zip(&readers) {
            n.shared = *r > 1;
            if let Op::Warp(w) = &n.op {
                keys.push(w.key);
            }
        }
        let mut classes: Vec<[u64; 3]> = Vec::new();
        for n in &mut self.nodes {
            let Op::Warp(w) = &mut n.op else { continue };
            let key = w.key;
            if keys.iter().filter(|k| **k == key).count() > 1 {
                let k = classes.iter().position(|c| *c == key).unwrap_or_else(|| {
                    classes.push(key);
                    classes.len() - 1
                });
                w.shared = Some(k);
            }
        }
        self.displacements = classes.len();
    }

    /// Fails unless the density is zero outside a finite box (a medium must be bounded).
    pub fn check_bounded(&self) -> Result<()> {
        if self.support().is_finite() {
            return Ok(());
        }
        // Walk down from the output along unbounded inputs to the node that starts it.
        let mut culprit = self.output();
        while let Some(i) = self
            .inputs_of(culprit)
            .into_iter()
            .find(|i| !self.support_of(*i).is_finite())
        {
            culprit = i;
        }
        let why = match &self.nodes[culprit].op {
            Op::Map(m) => format!(
                " (it maps 0 to {}, so it is nonzero wherever its input is 0)",
                m.zero_maps_to()
            ),
            Op::Constant(_) => " (a constant)".into(),
            Op::Noise(_) => " (noise is nonzero almost everywhere)".into(),
            Op::Vdb(_) => " (its value_offset is added everywhere)".into(),
            _ => String::new(),
        };
        bail!(
            "the density is nonzero everywhere: node '{}' is unbounded{why} and reaches the output '{}'; \
             multiply it by a shape (sphere, box) or a vdb node to bound the medium",
            self.nodes[culprit].name,
            self.nodes[self.output()].name
        );
    }
}
