//! The policy of `arith`: a small causal transformer language model (GPT-2
//! style: learned positions, pre-norm blocks of causal self-attention and a
//! GELU MLP), written out over tch tensors so that every weight comes from the
//! run's seed and sampling and scoring run exactly the same arithmetic.
//!
//! Sequences are `<bos> problem <sep> solution <eos>`. Batches left-pad the
//! prompts (so generation appends to one column for every row), give each row
//! positions that start at its first real token, and mask padding out of
//! attention. [`Lm::sample`] decodes a batch token by token with a key/value
//! cache; [`Lm::completion_logp`] scores given completions in one teacher-forced
//! pass (the GRPO update and the KL to the reference model).

use std::path::Path;

use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor, nn};

use super::tokenizer::{self, EOS, PAD};

/// Additive attention mask of a padded key: large enough that its weight is 0
/// in f32, finite so that a row with no real key stays finite.
const MASKED: f64 = -1.0e9;

/// File names inside a model directory.
pub const WEIGHTS_FILE: &str = "lm.safetensors";
/// The architecture, next to the weights.
pub const SPEC_FILE: &str = "lm.json";

/// The architecture.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LmSpec {
    /// Vocabulary size.
    pub vocab: usize,
    /// Width of the residual stream.
    pub d_model: usize,
    /// Attention heads (divide `d_model`).
    pub heads: usize,
    /// Transformer blocks.
    pub layers: usize,
    /// Width of the MLP.
    pub d_ff: usize,
    /// Longest sequence (prompt + completion), the number of positions.
    pub max_len: usize,
}

impl LmSpec {
    /// Checks the sizes; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        for (v, k) in [
            (self.vocab, "vocab"),
            (self.d_model, "d_model"),
            (self.heads, "heads"),
            (self.layers, "layers"),
            (self.d_ff, "d_ff"),
            (self.max_len, "max_len"),
        ] {
            if v == 0 {
                return Err(format!("model.{k} must be at least 1"));
            }
        }
        if !self.d_model.is_multiple_of(self.heads) {
            return Err(format!(
                "model.heads = {} must divide model.d_model = {}",
                self.heads, self.d_model
            ));
        }
        if self.vocab != tokenizer::SIZE {
            return Err(format!(
                "model.vocab = {} but the arith vocabulary has {} tokens",
                self.vocab,
                tokenizer::SIZE
            ));
        }
        Ok(())
    }
}

struct Block {
    ln1_w: Tensor,
    ln1_b: Tensor,
    w_qkv: Tensor,
    b_qkv: Tensor,
    w_o: Tensor,
    b_o: Tensor,
    ln2_w: Tensor,
    ln2_b: Tensor,
    w_1: Tensor,
    b_1: Tensor,
    w_2: Tensor,
    b_2: Tensor,
}

/// The language model.
pub struct Lm {
    vs: nn::VarStore,
    spec: LmSpec,
    tok: Tensor,
    pos: Tensor,
    blocks: Vec<Block>,
    lnf_w: Tensor,
    lnf_b: Tensor,
    w_out: Tensor,
    /// `[V]`: 0, or [`MASKED`] for the tokens no completion holds.
    never: Tensor,
}

impl std::fmt::Debug for Lm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lm")
            .field("spec", &self.spec)
            .finish_non_exhaustive()
    }
}

/// Prompts and (optionally) completions laid out as one padded batch.
#[derive(Debug)]
struct Layout {
    /// `[B, T]` token ids.
    ids: Tensor,
    /// `[B, T]` positions (0 at each row's first real token).
    pos: Tensor,
    /// `[B, 1, T, T]` additive mask: causal, padding keys masked.
    mask: Tensor,
    /// Width of the left-padded prompt block.
    prompt_width: usize,
    /// The longest row's real tokens.
    longest: usize,
}

/// Lays out prompts (left-padded) followed by completions (right-padded).
fn layout(prompts: &[&[u32]], completions: &[&[u32]]) -> Layout {
    let rows = prompts.len();
    let pw = prompts.iter().map(|p| p.len()).max().unwrap_or(0);
    let cw = completions.iter().map(|c| c.len()).max().unwrap_or(0);
    let t = pw + cw;
    let mut ids = vec![i64::from(PAD); rows * t];
    let mut pos = vec![0i64; rows * t];
    let mut real = vec![false; rows * t];
    for (r, p) in prompts.iter().enumerate() {
        let pad = pw - p.len();
        let c = completions.get(r).copied().unwrap_or(&[]);
        for (j, &tok) in p.iter().chain(c.iter()).enumerate() {
            let at = r * t + pad + j;
            ids[at] = i64::from(tok);
            pos[at] = j as i64;
            real[at] = true;
        }
    }
    let mut mask = vec![0f32; rows * t * t];
    for r in 0..rows {
        for i in 0..t {
            for j in 0..t {
                if j > i || !real[r * t + j] {
                    mask[(r * t + i) * t + j] = MASKED as f32;
                }
            }
        }
    }
    let (r, t) = (rows as i64, t as i64);
    Layout {
        ids: Tensor::from_slice(&ids).view([r, t]),
        pos: Tensor::from_slice(&pos).view([r, t]),
        mask: Tensor::from_slice(&mask).view([r, 1, t, t]),
        prompt_width: pw,
        longest: prompts
            .iter()
            .enumerate()
            .map(|(i, p)| p.len() + completions.get(i).map_or(0, |c| c.len()))
            .max()
            .unwrap_or(0),
    }
}

/// Completions laid out once for teacher-forced scoring (the learner reuses
/// it for every epoch and for the reference model).
#[derive(Debug)]
pub struct Prepared {
    layout: Layout,
    /// Flat `[B·T]` index of the logits that predict each completion token.
    at: Tensor,
    /// Each completion token, `[N, 1]`.
    target: Tensor,
}

impl Prepared {
    /// Lays out `completions` after their `prompts`.
    pub fn new(prompts: &[&[u32]], completions: &[&[u32]]) -> Result<Prepared> {
        if prompts.len() != completions.len() {
            bail!(
                "{} prompts for {} completions",
                prompts.len(),
                completions.len()
            );
        }
        let layout = layout(prompts, completions);
        // Row r's completion token j sits at column pw + j and is predicted at pw + j - 1.
        let t = layout.ids.size()[1];
        let mut at = Vec::new();
        let mut target = Vec::new();
        for (r, c) in completions.iter().enumerate() {
            for (j, &tok) in c.iter().enumerate() {
                at.push(r as i64 * t + (layout.prompt_width + j) as i64 - 1);
                target.push(i64::from(tok));
            }
        }
        Ok(Prepared {
            layout,
            at: Tensor::from_slice(&at),
            target: Tensor::from_slice(&target).unsqueeze(1),
        })
    }
}

/// One sampled completion.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampled {
    /// The tokens written, ending with EOS unless the length cap cut it.
    pub tokens: Vec<u32>,
    /// The log-probability of each token under the sampling distribution.
    pub logp: Vec<f32>,
}

impl Lm {
    /// A fresh model initialised from `seed` alone (GPT-2's scheme: weights
    /// with standard deviation 0.02, residual projections scaled down by
    /// `sqrt(2 · layers)`, layer norms at identity).
    pub fn new(spec: LmSpec, seed: u64) -> Lm {
        let vs = nn::VarStore::new(Device::Cpu);
        let root = vs.root();
        let (v, d, f, t) = (
            spec.vocab as i64,
            spec.d_model as i64,
            spec.d_ff as i64,
            spec.max_len as i64,
        );
        let z = nn::Init::Const(0.0);
        let one = nn::Init::Const(1.0);
        let blocks = (0..spec.layers)
            .map(|i| {
                let p = &root / format!("b{i}");
                Block {
                    ln1_w: p.var("ln1_w", &[d], one),
                    ln1_b: p.var("ln1_b", &[d], z),
                    w_qkv: p.var("w_qkv", &[d, 3 * d], z),
                    b_qkv: p.var("b_qkv", &[3 * d], z),
                    w_o: p.var("w_o", &[d, d], z),
                    b_o: p.var("b_o", &[d], z),
                    ln2_w: p.var("ln2_w", &[d], one),
                    ln2_b: p.var("ln2_b", &[d], z),
                    w_1: p.var("w_1", &[d, f], z),
                    b_1: p.var("b_1", &[f], z),
                    w_2: p.var("w_2", &[f, d], z),
                    b_2: p.var("b_2", &[d], z),
                }
            })
            .collect();
        let m = Lm {
            tok: root.var("tok", &[v, d], z),
            pos: root.var("pos", &[t, d], z),
            blocks,
            lnf_w: root.var("lnf_w", &[d], one),
            lnf_b: root.var("lnf_b", &[d], z),
            w_out: root.var("w_out", &[d, v], z),
            never: Tensor::from_slice(
                &(0..spec.vocab)
                    .map(|t| {
                        if (t as u32) < tokenizer::FIRST_WRITTEN {
                            MASKED as f32
                        } else {
                            0.0
                        }
                    })
                    .collect::<Vec<_>>(),
            ),
            vs,
            spec,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut vars: Vec<(String, Tensor)> = m.vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let residual = 1.0 / (2.0 * m.spec.layers as f32).sqrt();
        tch::no_grad(|| {
            for (name, var) in &mut vars {
                let leaf = name.rsplit('.').next().unwrap_or(name);
                if leaf.starts_with("ln") || leaf.starts_with("b_") {
                    continue;
                }
                let shape = var.size();
                let n: i64 = shape.iter().product();
                // Uniform with standard deviation `std`: bound std * sqrt(3).
                let std = if leaf == "w_o" || leaf == "w_2" {
                    0.02 * residual
                } else {
                    0.02
                };
                let bound = std * 3f32.sqrt();
                let vals: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
                var.copy_(&Tensor::from_slice(&vals).view(shape.as_slice()));
            }
        });
        m
    }

    /// The architecture.
    pub fn spec(&self) -> &LmSpec {
        &self.spec
    }

    /// The variables, for the optimiser.
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// Number of weights.
    pub fn parameters(&self) -> usize {
        self.vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel())
            .sum()
    }

    /// A frozen copy (the GRPO reference model).
    pub fn frozen_copy(&self) -> Result<Lm> {
        let mut m = Lm::new(self.spec.clone(), 0);
        m.vs.copy(&self.vs).context("copying model weights")?;
        m.vs.freeze();
        Ok(m)
    }

    fn split_heads(&self, x: &Tensor) -> Tensor {
        let s = x.size();
        let h = self.spec.heads as i64;
        x.view([s[0], s[1], h, s[2] / h]).transpose(1, 2)
    }

    fn merge_heads(&self, x: &Tensor) -> Tensor {
        let s = x.size();
        x.transpose(1, 2)
            .contiguous()
            .view([s[0], s[2], s[1] * s[3]])
    }

    /// One block on `x` (`[B, T, D]`); `past` holds this block's cached keys
    /// and values (`[B, H, T', dh]`), which are extended when given.
    fn block(
        &self,
        b: &Block,
        x: &Tensor,
        mask: &Tensor,
        past: Option<&mut (Tensor, Tensor)>,
    ) -> Tensor {
        let d = self.spec.d_model as i64;
        let h = x.layer_norm([d], Some(&b.ln1_w), Some(&b.ln1_b), 1e-5, false);
        let qkv = h.matmul(&b.w_qkv) + &b.b_qkv;
        let parts = qkv.split(d, -1);
        let q = self.split_heads(&parts[0]);
        let mut k = self.split_heads(&parts[1]);
        let mut v = self.split_heads(&parts[2]);
        if let Some(cache) = past {
            if cache.0.numel() > 0 {
                k = Tensor::cat(&[&cache.0, &k], 2);
                v = Tensor::cat(&[&cache.1, &v], 2);
            }
            *cache = (k.shallow_clone(), v.shallow_clone());
        }
        let y =
            Tensor::scaled_dot_product_attention(&q, &k, &v, Some(mask), 0.0, false, None, false);
        let x = x + self.merge_heads(&y).matmul(&b.w_o) + &b.b_o;
        let h = x.layer_norm([d], Some(&b.ln2_w), Some(&b.ln2_b), 1e-5, false);
        let m = (h.matmul(&b.w_1) + &b.b_1).gelu("tanh").matmul(&b.w_2) + &b.b_2;
        x + m
    }

    fn embed(&self, ids: &Tensor, pos: &Tensor) -> Tensor {
        self.tok
            .index_select(0, &ids.flatten(0, -1))
            .view([ids.size()[0], ids.size()[1], -1])
            + self
                .pos
                .index_select(0, &pos.flatten(0, -1))
                .view([pos.size()[0], pos.size()[1], -1])
    }

    /// Next-token logits; the tokens a completion never holds (padding, BOS,
    /// SEP) are masked so that sampling and scoring share one distribution
    /// over the admissible tokens.
    fn logits(&self, x: &Tensor) -> Tensor {
        let d = self.spec.d_model as i64;
        x.layer_norm([d], Some(&self.lnf_w), Some(&self.lnf_b), 1e-5, false)
            .matmul(&self.w_out)
            + &self.never
    }

    /// Log-probabilities of every completion token given its prompt, under the
    /// softmax at `temperature`: one flat `[Σ len]` tensor, completions in
    /// order (the layout of a batch of trajectories), and the entropy of each
    /// of those next-token distributions.
    pub fn completion_logp(
        &self,
        prompts: &[&[u32]],
        completions: &[&[u32]],
        temperature: f64,
    ) -> Result<(Tensor, Tensor)> {
        let p = Prepared::new(prompts, completions)?;
        if p.layout.longest > self.spec.max_len {
            bail!(
                "a sequence of {} tokens is longer than the model's {} positions",
                p.layout.longest,
                self.spec.max_len
            );
        }
        Ok(self.prepared_logp(&p, temperature))
    }

    /// [`Lm::completion_logp`] of a prepared batch. Positions past the
    /// model's last are read as the last (callers keep sequences within it).
    pub fn prepared_logp(&self, p: &Prepared, temperature: f64) -> (Tensor, Tensor) {
        let l = &p.layout;
        let pos = l.pos.clamp_max(self.spec.max_len as i64 - 1);
        let mut x = self.embed(&l.ids, &pos);
        for b in &self.blocks {
            x = self.block(b, &x, &l.mask, None);
        }
        // Only the positions that predict a completion token need logits
        // (the final norm and projection act on each position alone).
        let d = self.spec.d_model as i64;
        let logits = self.logits(&x.reshape([-1, d]).index_select(0, &p.at));
        let logits = if temperature == 1.0 {
            logits
        } else {
            logits / temperature
        };
        let rows = logits.log_softmax(-1, Kind::Float);
        let picked = rows.gather(1, &p.target, false).squeeze_dim(1);
        // Masked tokens contribute exp(-1e9) * -1e9 = 0.
        let entropy = -(rows.exp() * &rows).sum_dim_intlist(-1, false, Kind::Float);
        (picked, entropy)
    }

    /// The teacher-forced cross-entropy of `completions` given `prompts`
    /// (mean over completion tokens): the pre-training loss.
    pub fn nll(&self, prompts: &[&[u32]], completions: &[&[u32]]) -> Result<Tensor> {
        let (lp, _) = self.completion_logp(prompts, completions, 1.0)?;
        Ok(-lp.mean(Kind::Float))
    }

    /// Writes completions for every prompt, all rows in lockstep, until each
    /// has written EOS or `max_new` tokens. Samples from the softmax at
    /// `temperature` (or takes the most likely token with `greedy`).
    pub fn sample(
        &self,
        prompts: &[&[u32]],
        max_new: usize,
        temperature: f64,
        greedy: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Sampled>> {
        let rows = prompts.len();
        let mut out: Vec<Sampled> = (0..rows)
            .map(|_| Sampled {
                tokens: Vec::with_capacity(max_new),
                logp: Vec::with_capacity(max_new),
            })
            .collect();
        if rows == 0 || max_new == 0 {
            return Ok(out);
        }
        let mut dec = Decoder::new(self, prompts)?;
        let max_new = max_new.min(dec.room());
        let mut running: Vec<usize> = (0..rows).collect();
        let mut lp = Vec::new();
        let mut feed = Vec::with_capacity(rows);
        for _ in 0..max_new {
            dec.log_probs(&running, temperature, &mut lp)?;
            feed.clear();
            for (k, row) in lp.chunks_exact(self.spec.vocab).enumerate() {
                let t = if greedy {
                    argmax(row)
                } else {
                    sample(row, rng)
                };
                let r = running[k];
                out[r].tokens.push(t as u32);
                out[r].logp.push(row[t]);
                feed.push(t as u32);
            }
            dec.advance(self, &running, &feed)?;
            running.retain(|&r| out[r].tokens.last() != Some(&EOS));
            if running.is_empty() {
                break;
            }
        }
        Ok(out)
    }

    /// Writes the weights and the architecture into `dir` (each file written
    /// under a temporary name, then renamed: a crash leaves no half model).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let spec = serde_json::to_string_pretty(&self.spec)?;
        let tmp = dir.join(format!(".tmp.{SPEC_FILE}"));
        std::fs::write(&tmp, spec).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, dir.join(SPEC_FILE))
            .with_context(|| format!("renaming {}", tmp.display()))?;
        // tch picks the format from the extension: keep `.safetensors` last.
        let tmp = dir.join(format!(".tmp.{WEIGHTS_FILE}"));
        self.vs
            .save(&tmp)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, dir.join(WEIGHTS_FILE))
            .with_context(|| format!("renaming {}", tmp.display()))
    }

    /// Loads a model written by [`Lm::save`].
    pub fn load(dir: &Path) -> Result<Lm> {
        let p = dir.join(SPEC_FILE);
        let text = std::fs::read_to_string(&p).with_context(|| {
            format!(
                "reading {}: expected a model directory (it holds {SPEC_FILE} and {WEIGHTS_FILE})",
                p.display()
            )
        })?;
        let spec: LmSpec = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a language-model description", p.display()))?;
        spec.validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        let mut m = Lm::new(spec, 0);
        let w = dir.join(WEIGHTS_FILE);
        m.vs.load(&w).with_context(|| {
            format!(
                "loading {}: the weights do not match {SPEC_FILE}",
                w.display()
            )
        })?;
        Ok(m)
    }
}

/// Incremental decoding of a batch: the key/value cache of every row and the
/// logits of each row's next token. Rows advance together (one column per
/// step); a row that is not advanced gets padding, masked out of attention.
pub struct Decoder {
    caches: Vec<(Tensor, Tensor)>,
    /// `[B, 1, 1, T]` additive mask of the cached keys.
    key_mask: Tensor,
    /// Position of each row's next token.
    next_pos: Vec<i64>,
    /// Tokens each row has been fed after its prompt.
    fed: Vec<usize>,
    /// `[B, V]` logits of each row's next token.
    logits: Tensor,
    /// Columns used (prompt width + steps).
    width: usize,
    max_len: usize,
}

impl std::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decoder")
            .field("rows", &self.fed.len())
            .field("width", &self.width)
            .finish_non_exhaustive()
    }
}

impl Decoder {
    /// Reads the prompts (one forward pass) and fills the cache.
    pub fn new(lm: &Lm, prompts: &[&[u32]]) -> Result<Decoder> {
        tch::no_grad(|| {
            let l = layout(prompts, &[]);
            if l.longest >= lm.spec.max_len {
                bail!(
                    "a prompt of {} tokens leaves no room in the model's {} positions",
                    l.longest,
                    lm.spec.max_len
                );
            }
            let pw = l.prompt_width as i64;
            let mut caches: Vec<(Tensor, Tensor)> = lm
                .blocks
                .iter()
                .map(|_| (Tensor::new(), Tensor::new()))
                .collect();
            let mut x = lm.embed(&l.ids, &l.pos);
            for (b, c) in lm.blocks.iter().zip(caches.iter_mut()) {
                x = lm.block(b, &x, &l.mask, Some(c));
            }
            Ok(Decoder {
                caches,
                // Keys that are padding stay masked for every later query.
                key_mask: l.mask.select(2, pw - 1).unsqueeze(2),
                next_pos: prompts.iter().map(|p| p.len() as i64).collect(),
                fed: vec![0; prompts.len()],
                logits: lm.logits(&x.select(1, pw - 1)),
                width: l.prompt_width,
                max_len: lm.spec.max_len,
            })
        })
    }

    /// Steps left before the model runs out of positions.
    pub fn room(&self) -> usize {
        self.max_len.saturating_sub(self.width)
    }

    /// Tokens fed to each row after its prompt.
    pub fn fed(&self) -> &[usize] {
        &self.fed
    }

    /// Next-token log-probabilities at `temperature` of `rows`, row after row
    /// (`rows.len() × V` values) into `out`.
    pub fn log_probs(&self, rows: &[usize], temperature: f64, out: &mut Vec<f32>) -> Result<()> {
        let idx = Tensor::from_slice(&rows.iter().map(|&r| r as i64).collect::<Vec<_>>());
        let logits = self.logits.index_select(0, &idx);
        let logits = if temperature == 1.0 {
            logits
        } else {
            logits / temperature
        };
        let lp = logits.log_softmax(-1, Kind::Float);
        *out = Vec::<f32>::try_from(lp.flatten(0, -1)).context("reading log-probs")?;
        Ok(())
    }

    /// Feeds `tokens[k]` to row `rows[k]` (padding to every other row) and
    /// computes the next logits.
    pub fn advance(&mut self, lm: &Lm, rows: &[usize], tokens: &[u32]) -> Result<()> {
        if self.width >= self.max_len {
            bail!("the model has no positions left ({} used)", self.width);
        }
        let n = self.fed.len();
        let mut ids = vec![i64::from(PAD); n];
        let mut real = vec![MASKED as f32; n];
        for (&r, &t) in rows.iter().zip(tokens) {
            ids[r] = i64::from(t);
            real[r] = 0.0;
            self.fed[r] += 1;
        }
        tch::no_grad(|| {
            let ids = Tensor::from_slice(&ids).view([n as i64, 1]);
            let pos = Tensor::from_slice(&self.next_pos).view([n as i64, 1]);
            let col = Tensor::from_slice(&real).view([n as i64, 1, 1, 1]);
            self.key_mask = Tensor::cat(&[&self.key_mask, &col], 3);
            let mut x = lm.embed(&ids, &pos);
            for (b, c) in lm.blocks.iter().zip(self.caches.iter_mut()) {
                x = lm.block(b, &x, &self.key_mask, Some(c));
            }
            self.logits = lm.logits(&x.select(1, 0));
        });
        for &r in rows {
            self.next_pos[r] = (self.next_pos[r] + 1).min(self.max_len as i64 - 1);
        }
        self.width += 1;
        Ok(())
    }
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

/// Inverse-CDF sampling from log-probabilities.
fn sample(row: &[f32], rng: &mut ChaCha8Rng) -> usize {
    let u: f64 = rng.random();
    let mut acc = 0.0f64;
    for (i, &lp) in row.iter().enumerate() {
        acc += f64::from(lp).exp();
        if u < acc {
            return i;
        }
    }
    argmax(row)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> LmSpec {
        LmSpec {
            vocab: tokenizer::SIZE,
            d_model: 32,
            heads: 4,
            layers: 2,
            d_ff: 64,
            max_len: 48,
        }
    }

    /// Sampling with the cache and scoring in one pass agree, padding does not
    /// leak between rows, and initialisation depends on the seed alone.
    #[test]
    fn cached_sampling_matches_teacher_forced_scoring() {
        let m = Lm::new(spec(), 3);
        let a: Vec<u32> = vec![1, 24, 34, 6, 28, 22, 2];
        let b: Vec<u32> = vec![1, 25, 34, 9, 2];
        let prompts = [a.as_slice(), b.as_slice()];
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let s = m.sample(&prompts, 12, 1.3, false, &mut rng).unwrap();
        let comps: Vec<&[u32]> = s.iter().map(|x| x.tokens.as_slice()).collect();
        let (lp, _) = m.completion_logp(&prompts, &comps, 1.3).unwrap();
        let lp = Vec::<f32>::try_from(lp).unwrap();
        let want: Vec<f32> = s.iter().flat_map(|x| x.logp.clone()).collect();
        assert_eq!(lp.len(), want.len());
        for (x, y) in lp.iter().zip(&want) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }
        // Row b alone scores the same as inside the padded batch.
        let (alone, _) = m
            .completion_logp(&[b.as_slice()], &[comps[1]], 1.3)
            .unwrap();
        let alone = Vec::<f32>::try_from(alone).unwrap();
        for (x, y) in alone.iter().zip(&want[comps[0].len()..]) {
            assert!((x - y).abs() < 1e-4);
        }
        let m2 = Lm::new(spec(), 3);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        assert_eq!(m2.sample(&prompts, 12, 1.3, false, &mut rng).unwrap(), s);
        assert!(m.parameters() > 20_000);
    }

    #[test]
    fn save_and_load_round_trip_and_bad_specs_are_refused() {
        let m = Lm::new(spec(), 1);
        let dir = std::env::temp_dir().join(format!("derl-lm-{}", std::process::id()));
        m.save(&dir).unwrap();
        let l = Lm::load(&dir).unwrap();
        let p: &[u32] = &[1, 24, 2];
        let mut r1 = ChaCha8Rng::seed_from_u64(0);
        let mut r2 = ChaCha8Rng::seed_from_u64(0);
        assert_eq!(
            m.sample(&[p], 8, 1.0, false, &mut r1).unwrap(),
            l.sample(&[p], 8, 1.0, false, &mut r2).unwrap()
        );
        std::fs::write(
            dir.join(SPEC_FILE),
            r#"{"vocab":59,"d_model":30,"heads":4,"layers":1,"d_ff":8,"max_len":8}"#,
        )
        .unwrap();
        let e = Lm::load(&dir).unwrap_err().to_string();
        assert!(e.contains("must divide"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
        let long = vec![1u32; 60];
        assert!(m.completion_logp(&[&long], &[&[3]], 1.0).is_err());
    }
}
