//! The action-scoring policy: a small tch MLP that maps each (state, action)
//! feature row to a logit, with the distribution taken over the admissible
//! actions only (padding is masked out).
//!
//! Scoring actions from features instead of a fixed output layer is what lets
//! the policy act on object instances and layouts it never saw. Any
//! environment that encodes its admissible actions as feature rows
//! ([`ActionFeatures`]) can be played by it.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hash, Hasher};
use std::path::Path;

use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use super::{Choice, LogProbs, Policy, Record, Sampling, Trainable, argmax, sample};
use crate::env::Environment;

/// Logit added to padded (non-admissible) slots: large enough that their
/// probability is exactly 0 in f32, small enough that `0 * logp` stays finite.
const MASKED: f32 = -1.0e9;

/// What [`ActionMlp`] needs of an environment: one fixed-width feature row
/// per admissible action.
pub trait ActionFeatures: Environment {
    /// Width of one row.
    fn feature_width(&self) -> usize;
    /// Appends one row of [`ActionFeatures::feature_width`] values per action
    /// in `actions` (the episode's admissible list, in order) to `out`.
    fn encode(&self, episode: &Self::Episode, actions: &[Self::Action], out: &mut Vec<f32>);
}

/// `[policy]` of an MLP-played environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlpConfig {
    /// Hidden layer widths of the action-scoring MLP.
    pub hidden: Vec<usize>,
}

impl Default for MlpConfig {
    fn default() -> Self {
        MlpConfig {
            hidden: vec![64, 64],
        }
    }
}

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

/// A batch of decision points for one forward pass: every distinct feature
/// row once, and where its score goes among `steps × width` slots (padded to
/// the widest decision point).
///
/// Why distinct rows: the MLP scores each row on its own, so a row that occurs
/// many times (the copies of one task start in the same state; two doors the
/// features cannot tell apart) needs scoring once — the same value, found for
/// a fraction of the matrix products, and the backward pass sums the same
/// gradients (in another order). Why packed: padding the feature rows to the
/// widest step multiplied zero rows; only the scores, one float per slot, are
/// padded now.
#[derive(Debug)]
pub struct Packed {
    /// The distinct feature rows, `[unique, features]` (at least one row).
    pub rows: Tensor,
    /// For each slot (`steps × width`, row-major), the row it scores; padding
    /// slots name row 0 and are masked.
    pub index: Tensor,
    /// 0 for admissible slots, [`MASKED`] for padding, `[steps, width]`.
    pub mask: Tensor,
    /// Decision points.
    pub steps: usize,
    /// Slots per decision point (the most admissible actions of any).
    pub width: usize,
}

/// A feature row compared and hashed by its bit pattern.
#[derive(Clone, Copy)]
struct Row<'a>(&'a [f32]);

impl PartialEq for Row<'_> {
    fn eq(&self, other: &Self) -> bool {
        self.0.len() == other.0.len()
            && self
                .0
                .iter()
                .zip(other.0)
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

impl Eq for Row<'_> {}

impl Hash for Row<'_> {
    fn hash<H: Hasher>(&self, state: &mut H) {
        // Two features per word: half the mixing steps.
        let mut pairs = self.0.chunks_exact(2);
        for p in &mut pairs {
            state.write_u64(u64::from(p[0].to_bits()) | (u64::from(p[1].to_bits()) << 32));
        }
        for x in pairs.remainder() {
            state.write_u32(x.to_bits());
        }
    }
}

/// FxHash's multiply-rotate: the rows are short and hashed by the ten
/// thousand per update, where SipHash costs a visible share of the run.
#[derive(Default)]
struct RowHasher(u64);

impl Hasher for RowHasher {
    fn finish(&self) -> u64 {
        // Features such as 0.0 and 1.0 have all-zero low bits, which the
        // multiplications leave poorly mixed: murmur3's finaliser spreads them.
        let h = (self.0 ^ (self.0 >> 33)).wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^ (h >> 33)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u32(&mut self, i: u32) {
        self.write_u64(u64::from(i));
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

impl Packed {
    /// Packs ragged decision points: step `i` has `counts[i]` actions whose
    /// feature rows follow each other in `flat`.
    pub fn new(flat: &[f32], counts: &[u32], features: usize) -> Packed {
        let steps = counts.len();
        let width = counts.iter().copied().max().unwrap_or(1).max(1) as usize;
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        let mut index = vec![0i64; steps * width];
        let mut mask = vec![MASKED; steps * width];
        let mut unique: Vec<f32> = Vec::with_capacity(flat.len());
        let mut seen: HashMap<Row<'_>, i64, BuildHasherDefault<RowHasher>> =
            HashMap::with_capacity_and_hasher(total, BuildHasherDefault::default());
        let mut src = 0;
        for (i, &c) in counts.iter().enumerate() {
            for slot in i * width..i * width + c as usize {
                let row = Row(&flat[src..src + features]);
                src += features;
                let next = seen.len() as i64;
                let k = *seen.entry(row).or_insert_with(|| {
                    unique.extend_from_slice(row.0);
                    next
                });
                index[slot] = k;
                mask[slot] = 0.0;
            }
        }
        let mut n = seen.len();
        if n == 0 {
            // No admissible action anywhere: one zero row for the masked slots to name.
            unique.resize(features, 0.0);
            n = 1;
        }
        Packed {
            rows: Tensor::from_slice(&unique).view([n as i64, features as i64]),
            index: Tensor::from_slice(&index),
            mask: Tensor::from_slice(&mask).view([steps as i64, width as i64]),
            steps,
            width,
        }
    }

    /// Distinct feature rows.
    pub fn unique_rows(&self) -> usize {
        self.rows.size()[0] as usize
    }
}

/// The action-scoring MLP: its weights and architecture.
#[derive(Debug)]
pub struct ActionMlp {
    vs: nn::VarStore,
    net: nn::Sequential,
    spec: PolicySpec,
}

impl ActionMlp {
    /// A fresh policy, initialised from `seed` alone (not from libtorch's global
    /// generator, which parallel inner runs would share).
    pub fn new(spec: PolicySpec, seed: u64) -> ActionMlp {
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
        ActionMlp { vs, net, spec }
    }

    /// The architecture.
    pub fn spec(&self) -> &PolicySpec {
        &self.spec
    }

    /// Log-probabilities of every slot, `[steps, width]` (padding gets ~-1e9).
    pub fn slot_log_probs(&self, batch: &Packed, temperature: f64) -> Tensor {
        let scores = self.net.forward(&batch.rows).squeeze_dim(-1);
        let logits = scores
            .index_select(0, &batch.index)
            .view([batch.steps as i64, batch.width as i64]);
        let logits = if temperature == 1.0 {
            logits
        } else {
            logits / temperature
        };
        (logits + &batch.mask).log_softmax(-1, Kind::Float)
    }

    /// Samples one action per row (or takes the most likely with `greedy`);
    /// returns the chosen slots and their log-probabilities.
    pub fn sample_slots(
        &self,
        batch: &Packed,
        temperature: f64,
        greedy: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Vec<u32>, Vec<f32>)> {
        let lp = tch::no_grad(|| self.slot_log_probs(batch, temperature));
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
    pub fn save_to(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let spec = serde_json::to_string_pretty(&self.spec)?;
        std::fs::write(dir.join(SPEC_FILE), spec)
            .with_context(|| format!("writing {}", dir.join(SPEC_FILE).display()))?;
        self.vs
            .save(dir.join(WEIGHTS_FILE))
            .with_context(|| format!("writing {}", dir.join(WEIGHTS_FILE).display()))
    }

    /// Loads a policy written by [`ActionMlp::save_to`] (a run directory works
    /// too: its `policy/` subdirectory is used).
    pub fn load_from(dir: &Path) -> Result<ActionMlp> {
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
        let mut p = ActionMlp::new(spec, 0);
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

/// The decisions of [`ActionMlp`]: each step's feature rows, its number of
/// admissible actions and the chosen slot.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MlpRecord {
    /// Feature rows of every decision, concatenated (`action_counts[s]` rows per step).
    pub features: Vec<f32>,
    /// Admissible actions per step.
    pub action_counts: Vec<u32>,
    /// Chosen slot per step.
    pub chosen: Vec<u32>,
    /// Width of one feature row.
    pub width: usize,
}

impl Record for MlpRecord {
    fn append(&mut self, other: MlpRecord) {
        if self.chosen.is_empty() {
            self.width = other.width;
        }
        self.features.extend_from_slice(&other.features);
        self.action_counts.extend_from_slice(&other.action_counts);
        self.chosen.extend_from_slice(&other.chosen);
    }

    fn decisions(&self) -> usize {
        self.chosen.len()
    }
}

/// A batch's decisions as tensors: packed feature rows and the chosen slots.
#[derive(Debug)]
pub struct MlpInput {
    packed: Packed,
    chosen: Tensor,
}

/// Buffers of one rollout: the running episodes' feature rows and counts.
#[derive(Debug, Default)]
pub struct MlpScratch {
    flat: Vec<f32>,
    counts: Vec<u32>,
}

impl Trainable for ActionMlp {
    type Config = MlpConfig;
    type Record = MlpRecord;
    type Input = MlpInput;

    fn check_config(cfg: &MlpConfig) -> Result<(), String> {
        if cfg.hidden.is_empty() || cfg.hidden.contains(&0) {
            return Err("policy.hidden must list at least one positive layer width".into());
        }
        Ok(())
    }

    fn input(record: &MlpRecord) -> Result<MlpInput> {
        let chosen: Vec<i64> = record.chosen.iter().map(|&c| i64::from(c)).collect();
        Ok(MlpInput {
            packed: Packed::new(&record.features, &record.action_counts, record.width),
            chosen: Tensor::from_slice(&chosen).unsqueeze(1),
        })
    }

    fn log_probs(&self, input: &MlpInput, temperature: f64, entropy: bool) -> LogProbs {
        let all = self.slot_log_probs(&input.packed, temperature);
        let chosen = all.gather(1, &input.chosen, false).squeeze_dim(1);
        // Padded slots contribute exp(-1e9) * -1e9 = 0.
        let entropy = entropy
            .then(|| tch::no_grad(|| -(all.exp() * &all).sum_dim_intlist(-1, false, Kind::Float)));
        LogProbs { chosen, entropy }
    }

    fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    fn frozen_copy(&self) -> Result<ActionMlp> {
        let mut p = ActionMlp::new(self.spec.clone(), 0);
        p.vs.copy(&self.vs).context("copying policy weights")?;
        p.vs.freeze();
        Ok(p)
    }

    fn save(&self, dir: &Path) -> Result<()> {
        self.save_to(dir)
    }
}

impl<E: ActionFeatures> Policy<E> for ActionMlp {
    type Scratch = MlpScratch;

    fn init(env: &E, cfg: &MlpConfig, seed: u64, _cache: &Path) -> Result<ActionMlp> {
        <ActionMlp as Trainable>::check_config(cfg).map_err(anyhow::Error::msg)?;
        Ok(ActionMlp::new(
            PolicySpec {
                features: env.feature_width(),
                hidden: cfg.hidden.clone(),
            },
            seed,
        ))
    }

    fn load(env: &E, dir: &Path) -> Result<ActionMlp> {
        let p = ActionMlp::load_from(dir)?;
        if p.spec.features != env.feature_width() {
            bail!(
                "the policy in {} reads {} features; environment `{}` has {}",
                dir.display(),
                p.spec.features,
                env.name(),
                env.feature_width()
            );
        }
        Ok(p)
    }

    fn act(
        &self,
        env: &E,
        episodes: &[E::Episode],
        running: &[usize],
        admissible: &[Vec<E::Action>],
        sampling: Sampling,
        rng: &mut ChaCha8Rng,
        scratch: &mut MlpScratch,
        records: Option<&mut [MlpRecord]>,
        choices: &mut Vec<Choice>,
    ) -> Result<()> {
        let f = env.feature_width();
        scratch.flat.clear();
        scratch.counts.clear();
        for &i in running {
            env.encode(&episodes[i], &admissible[i], &mut scratch.flat);
            scratch.counts.push(admissible[i].len() as u32);
        }
        let batch = Packed::new(&scratch.flat, &scratch.counts, f);
        let (slots, logps) =
            self.sample_slots(&batch, sampling.temperature, sampling.greedy, rng)?;
        if let Some(records) = records {
            let mut offset = 0;
            for (k, &i) in running.iter().enumerate() {
                let n = scratch.counts[k] as usize;
                let r = &mut records[i];
                r.width = f;
                r.features
                    .extend_from_slice(&scratch.flat[offset * f..(offset + n) * f]);
                r.action_counts.push(scratch.counts[k]);
                r.chosen.push(slots[k]);
                offset += n;
            }
        }
        choices.clear();
        choices.extend(
            slots
                .into_iter()
                .zip(logps)
                .map(|(slot, logp)| Choice { slot, logp }),
        );
        Ok(())
    }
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
        let p = ActionMlp::new(spec.clone(), 7);
        let flat = [0.1f32, 0.2, 0.3, 1.0, 0.0, 1.0, 0.5, 0.5, 0.5];
        let batch = Packed::new(&flat, &[2, 1], 3);
        let lp = Vec::<f32>::try_from(p.slot_log_probs(&batch, 1.0).flatten(0, -1)).unwrap();
        assert_eq!(lp.len(), 4);
        assert!(((lp[0].exp() + lp[1].exp()) - 1.0).abs() < 1e-5);
        assert_eq!(lp[2], 0.0);
        assert_eq!(lp[3].exp(), 0.0);
        let q = ActionMlp::new(spec, 7);
        let lq = Vec::<f32>::try_from(q.slot_log_probs(&batch, 1.0).flatten(0, -1)).unwrap();
        assert_eq!(lp, lq);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (chosen, _) = p.sample_slots(&batch, 1.0, false, &mut rng).unwrap();
        assert_eq!(chosen[1], 0);
    }

    /// Scoring each distinct row once gives every slot the log-probability
    /// that scoring every row gives it, and gradients as large.
    #[test]
    fn packed_rows_score_like_every_row() {
        let spec = PolicySpec {
            features: 2,
            hidden: vec![5],
        };
        let p = ActionMlp::new(spec, 3);
        // Steps of 3, 1 and 2 actions; row [1, 0] occurs three times, [0, 1] twice.
        let flat = [
            1.0f32, 0.0, 0.0, 1.0, 0.5, 0.5, // step 0
            1.0, 0.0, // step 1
            0.0, 1.0, 1.0, 0.0, // step 2
        ];
        let counts = [3u32, 1, 2];
        let packed = Packed::new(&flat, &counts, 2);
        assert_eq!(packed.unique_rows(), 3);
        assert_eq!((packed.steps, packed.width), (3, 3));
        let got = p.slot_log_probs(&packed, 0.7);
        let all = p.net.forward(&Tensor::from_slice(&flat).view([6, 2]));
        let all: Vec<f32> = Vec::try_from(all.flatten(0, -1)).unwrap();
        let lp: Vec<f32> = Vec::try_from(got.flatten(0, -1)).unwrap();
        let mut offset = 0;
        for (i, &c) in counts.iter().enumerate() {
            let s: Vec<f64> = all[offset..offset + c as usize]
                .iter()
                .map(|&x| f64::from(x) / 0.7)
                .collect();
            let lse = s.iter().map(|x| x.exp()).sum::<f64>().ln();
            for (k, x) in s.iter().enumerate() {
                let want = x - lse;
                let have = f64::from(lp[i * 3 + k]);
                assert!(
                    (want - have).abs() < 1e-5,
                    "step {i} slot {k}: {have} vs {want}"
                );
            }
            for k in c as usize..3 {
                assert_eq!(lp[i * 3 + k].exp(), 0.0, "padding of step {i}");
            }
            offset += c as usize;
        }
        // Gradients through the shared rows equal those through every row:
        // the chosen slots 0, 0, 1 summed, against the same sum from `all`.
        got.gather(1, &Tensor::from_slice(&[0i64, 0, 1]).unsqueeze(1), false)
            .sum(Kind::Float)
            .backward();
        let q = ActionMlp::new(p.spec.clone(), 3);
        let s = q
            .net
            .forward(&Tensor::from_slice(&flat).view([6, 2]))
            .squeeze_dim(-1)
            / 0.7;
        let pick = |k: i64, from: i64, n: i64| {
            s.get(k) - s.narrow(0, from, n).logsumexp([0i64].as_slice(), false)
        };
        (pick(0, 0, 3) + pick(3, 3, 1) + pick(5, 4, 2)).backward();
        let grads = |m: &ActionMlp| {
            let mut v: Vec<(String, Vec<f32>)> =
                m.vs.variables()
                    .into_iter()
                    .map(|(k, t)| (k, Vec::try_from(t.grad().flatten(0, -1)).unwrap()))
                    .collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        };
        let (gp, gq) = (grads(&p), grads(&q));
        assert!(gq.iter().any(|(_, g)| g.iter().any(|x| *x != 0.0)));
        for ((name, a), (_, b)) in gp.iter().zip(&gq) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() < 1e-5, "{name}: {x} vs {y}");
            }
        }
    }
}
