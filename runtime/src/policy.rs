//! The action-scoring policy: a small tch MLP that maps each (state, action)
//! feature row to a logit, with the distribution taken over the admissible
//! actions only (padding is masked out).
//!
//! Scoring actions from features instead of a fixed output layer is what lets
//! the policy act on object instances and layouts it never saw.

use std::path::Path;

use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// Logit added to padded (non-admissible) slots: large enough that their
/// probability is exactly 0 in f32, small enough that `0 * logp` stays finite.
const MASKED: f32 = -1.0e9;

/// File names inside a policy directory.
pub const WEIGHTS_FILE: &str = "policy.safetensors";
/// The architecture, written next to the weights.
pub const SPEC_FILE: &str = "policy.json";

/// The architecture of a policy: enough to rebuild it before loading weights.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// Width of one feature row.
    pub features: usize,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
}

/// A batch of decision points, padded to the widest one: `rows × width × features`.
#[derive(Debug)]
pub struct Padded {
    /// Feature rows, `[rows, width, features]`.
    pub features: Tensor,
    /// 0 for admissible slots, [`MASKED`] for padding, `[rows, width]`.
    pub mask: Tensor,
    /// Admissible actions per row.
    pub width: usize,
}

impl Padded {
    /// Pads ragged decision points: row `i` has `counts[i]` actions whose
    /// feature rows follow each other in `flat`.
    pub fn new(flat: &[f32], counts: &[u32], features: usize) -> Padded {
        let rows = counts.len();
        let width = counts.iter().copied().max().unwrap_or(1).max(1) as usize;
        let mut feats = vec![0f32; rows * width * features];
        let mut mask = vec![MASKED; rows * width];
        let mut src = 0;
        for (i, &c) in counts.iter().enumerate() {
            let c = c as usize;
            let n = c * features;
            let dst = i * width * features;
            feats[dst..dst + n].copy_from_slice(&flat[src..src + n]);
            mask[i * width..i * width + c].fill(0.0);
            src += n;
        }
        Padded {
            features: Tensor::from_slice(&feats).view([rows as i64, width as i64, features as i64]),
            mask: Tensor::from_slice(&mask).view([rows as i64, width as i64]),
            width,
        }
    }
}

/// A policy: its weights and architecture.
#[derive(Debug)]
pub struct Policy {
    vs: nn::VarStore,
    net: nn::Sequential,
    spec: PolicySpec,
}

impl Policy {
    /// A fresh policy, initialised from `seed` alone (not from libtorch's global
    /// generator, which parallel inner runs would share).
    pub fn new(spec: PolicySpec, seed: u64) -> Policy {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = build(&vs.root(), &spec);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let last = spec.hidden.len();
        tch::no_grad(|| {
            for (name, var) in &mut vars {
                let shape = var.size();
                let n: i64 = shape.iter().product();
                let vals: Vec<f32> = if name.ends_with("bias") {
                    vec![0.0; n as usize]
                } else {
                    // Uniform(-1/sqrt(fan_in), 1/sqrt(fan_in)), like torch's default;
                    // the output layer 10x smaller so the first policy is near uniform.
                    let fan_in = shape[1] as f32;
                    let mut bound = 1.0 / fan_in.sqrt();
                    if name.starts_with(&format!("l{last}.")) {
                        bound *= 0.1;
                    }
                    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
                };
                var.copy_(&Tensor::from_slice(&vals).view(shape.as_slice()));
            }
        });
        Policy { vs, net, spec }
    }

    /// The architecture.
    pub fn spec(&self) -> &PolicySpec {
        &self.spec
    }

    /// The variables, for the optimiser.
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// A frozen copy (the GRPO reference policy).
    pub fn frozen_copy(&self) -> Result<Policy> {
        let mut p = Policy::new(self.spec.clone(), 0);
        p.vs.copy(&self.vs).context("copying policy weights")?;
        p.vs.freeze();
        Ok(p)
    }

    /// Log-probabilities of every slot, `[rows, width]` (padding gets ~-1e9).
    pub fn log_probs(&self, batch: &Padded, temperature: f64) -> Tensor {
        let logits = self.net.forward(&batch.features).squeeze_dim(-1);
        let logits = if temperature == 1.0 {
            logits
        } else {
            logits / temperature
        };
        (logits + &batch.mask).log_softmax(-1, Kind::Float)
    }

    /// Samples one action per row (or takes the most likely with `greedy`);
    /// returns the chosen slots and their log-probabilities.
    pub fn act(
        &self,
        batch: &Padded,
        temperature: f64,
        greedy: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Vec<u32>, Vec<f32>)> {
        let lp = tch::no_grad(|| self.log_probs(batch, temperature));
        let lp: Vec<f32> = Vec::<f32>::try_from(lp.flatten(0, -1)).context("reading log-probs")?;
        let w = batch.width;
        let mut chosen = Vec::with_capacity(lp.len() / w);
        let mut logps = Vec::with_capacity(lp.len() / w);
        for row in lp.chunks_exact(w) {
            let k = if greedy {
                argmax(row)
            } else {
                sample(row, rng)
            };
            chosen.push(k as u32);
            logps.push(row[k]);
        }
        Ok((chosen, logps))
    }

    /// Writes the weights and the architecture into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let spec = serde_json::to_string_pretty(&self.spec)?;
        std::fs::write(dir.join(SPEC_FILE), spec)
            .with_context(|| format!("writing {}", dir.join(SPEC_FILE).display()))?;
        self.vs
            .save(dir.join(WEIGHTS_FILE))
            .with_context(|| format!("writing {}", dir.join(WEIGHTS_FILE).display()))
    }

    /// Loads a policy written by [`Policy::save`] (a run directory works too:
    /// its `policy/` subdirectory is used).
    pub fn load(dir: &Path) -> Result<Policy> {
        let dir = if dir.join("policy").join(SPEC_FILE).exists() {
            dir.join("policy")
        } else {
            dir.to_path_buf()
        };
        let spec_path = dir.join(SPEC_FILE);
        let text = std::fs::read_to_string(&spec_path).with_context(|| {
            format!(
                "reading {}: expected a policy directory written by `derl train` \
                 (it holds {SPEC_FILE} and {WEIGHTS_FILE})",
                spec_path.display()
            )
        })?;
        let spec: PolicySpec = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a policy description", spec_path.display()))?;
        if spec.features == 0 || spec.hidden.contains(&0) {
            bail!("{}: layer widths must be positive", spec_path.display());
        }
        let mut p = Policy::new(spec, 0);
        p.vs.load(dir.join(WEIGHTS_FILE)).with_context(|| {
            format!(
                "loading {}: the weights do not match {SPEC_FILE}",
                dir.join(WEIGHTS_FILE).display()
            )
        })?;
        Ok(p)
    }
}

fn build(root: &nn::Path, spec: &PolicySpec) -> nn::Sequential {
    let mut net = nn::seq();
    let mut width = spec.features as i64;
    for (i, &h) in spec.hidden.iter().enumerate() {
        net = net
            .add(nn::linear(
                root / format!("l{i}"),
                width,
                h as i64,
                Default::default(),
            ))
            .add_fn(|x| x.relu());
        width = h as i64;
    }
    let last = spec.hidden.len();
    net.add(nn::linear(
        root / format!("l{last}"),
        width,
        1,
        Default::default(),
    ))
}

fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in row.iter().enumerate() {
        if v > row[best] {
            best = i;
        }
    }
    best
}

/// Inverse-CDF sampling from log-probabilities (padded slots have probability 0).
fn sample(row: &[f32], rng: &mut ChaCha8Rng) -> usize {
    let u: f64 = rng.random();
    let mut acc = 0.0f64;
    let mut last_valid = 0;
    for (i, &lp) in row.iter().enumerate() {
        let p = f64::from(lp).exp();
        if p > 0.0 {
            last_valid = i;
        }
        acc += p;
        if u < acc {
            return i;
        }
    }
    // Rounding left the CDF just under 1: the last admissible slot.
    last_valid
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masked_slots_have_zero_probability_and_init_is_seeded() {
        let spec = PolicySpec {
            features: 3,
            hidden: vec![8],
        };
        let p = Policy::new(spec.clone(), 7);
        let flat = [0.1f32, 0.2, 0.3, 1.0, 0.0, 1.0, 0.5, 0.5, 0.5];
        let batch = Padded::new(&flat, &[2, 1], 3);
        let lp = Vec::<f32>::try_from(p.log_probs(&batch, 1.0).flatten(0, -1)).unwrap();
        assert_eq!(lp.len(), 4);
        assert!(((lp[0].exp() + lp[1].exp()) - 1.0).abs() < 1e-5);
        assert_eq!(lp[2], 0.0);
        assert_eq!(lp[3].exp(), 0.0);
        let q = Policy::new(spec, 7);
        let lq = Vec::<f32>::try_from(q.log_probs(&batch, 1.0).flatten(0, -1)).unwrap();
        assert_eq!(lp, lq);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (chosen, _) = p.act(&batch, 1.0, false, &mut rng).unwrap();
        assert_eq!(chosen[1], 0);
    }
}
