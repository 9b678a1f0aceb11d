//! The language model as a [`Policy`] of [`Arith`]: it reads each episode's
//! prompt and the tokens written so far and chooses the next token. Rollouts
//! decode all running episodes in lockstep with one key/value cache
//! ([`Decoder`], kept in the rollout's scratch); the learner rescoring a batch
//! runs one teacher-forced pass over every completion.
//!
//! A fresh policy is the cached base model ([`super::base`]), not random
//! weights: GRPO fine-tunes the pre-trained model, with the KL term pulling
//! towards it (the paper's reference model).

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn;

use super::base::{self, ModelConfig, PretrainConfig};
use super::env::{Arith, Episode, MAX_HORIZON};
use super::lm::{Decoder, Lm, Prepared};
use super::tokenizer::FIRST_WRITTEN;
use crate::policy::{self, Choice, LogProbs, Policy, Record, Sampling, Trainable};

/// `[policy]` of an arith run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LmConfig {
    /// The architecture.
    pub model: ModelConfig,
    /// How the base model is pre-trained.
    pub pretrain: PretrainConfig,
    /// Where base models are cached; empty: the run's own cache directory
    /// (`cache/` of a `derl run` directory, `DIR/cache` of `derl train --out DIR`).
    pub cache: PathBuf,
}

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            model: ModelConfig::default(),
            pretrain: PretrainConfig::default(),
            cache: PathBuf::new(),
        }
    }
}

/// The longest prompt any split can produce (six MATH steps, two distractors).
pub const MAX_PROMPT: usize = 80;

/// The policy: a language model.
#[derive(Debug)]
pub struct LmPolicy {
    /// The model.
    pub lm: Lm,
}

/// One trajectory's decisions: its prompt and the tokens written.
#[derive(Debug, Default)]
pub struct LmRecord {
    prompts: Vec<std::sync::Arc<[u32]>>,
    completions: Vec<Vec<u32>>,
}

impl Record for LmRecord {
    fn append(&mut self, other: LmRecord) {
        self.prompts.extend(other.prompts);
        self.completions.extend(other.completions);
    }
    fn decisions(&self) -> usize {
        self.completions.iter().map(Vec::len).sum()
    }
}

/// Buffers of one rollout: the decoder and the last log-probabilities.
#[derive(Debug, Default)]
pub struct LmScratch {
    decoder: Option<Decoder>,
    /// Tokens each episode had written when the decoder was built.
    base: Vec<usize>,
    lp: Vec<f32>,
    tokens: Vec<u32>,
}

impl Trainable for LmPolicy {
    type Config = LmConfig;
    type Record = LmRecord;
    type Input = Prepared;

    fn check_config(cfg: &LmConfig) -> Result<(), String> {
        cfg.model.spec().validate()?;
        cfg.pretrain.validate()?;
        if cfg.model.max_len < MAX_PROMPT + MAX_HORIZON {
            return Err(format!(
                "policy.model.max_len = {} must be at least {} (the longest prompt, {MAX_PROMPT}, plus the horizon, {MAX_HORIZON})",
                cfg.model.max_len,
                MAX_PROMPT + MAX_HORIZON
            ));
        }
        Ok(())
    }

    fn input(record: &LmRecord) -> Result<Prepared> {
        let prompts: Vec<&[u32]> = record.prompts.iter().map(|p| &p[..]).collect();
        let comps: Vec<&[u32]> = record.completions.iter().map(Vec::as_slice).collect();
        Prepared::new(&prompts, &comps)
    }

    fn log_probs(&self, input: &Prepared, temperature: f64, entropy: bool) -> LogProbs {
        let (chosen, h) = self.lm.prepared_logp(input, temperature);
        LogProbs {
            chosen,
            entropy: entropy.then(|| h.detach()),
        }
    }

    fn var_store(&self) -> &nn::VarStore {
        self.lm.var_store()
    }

    fn frozen_copy(&self) -> Result<LmPolicy> {
        Ok(LmPolicy {
            lm: self.lm.frozen_copy()?,
        })
    }

    fn save(&self, dir: &Path) -> Result<()> {
        self.lm.save(dir)
    }
}

impl LmPolicy {
    /// The cached base model of `cfg` (pre-trained first when missing).
    pub fn base(cfg: &LmConfig, cache: &Path) -> Result<LmPolicy> {
        let base = Self::cached_base(cfg, cache)?;
        Ok(LmPolicy {
            lm: Lm::load(&base.dir)?,
        })
    }

    /// [`base::ensure`] in the cache `cfg.cache` names, else in `cache`.
    fn cached_base(cfg: &LmConfig, cache: &Path) -> Result<base::Cached> {
        let cache = if cfg.cache.as_os_str().is_empty() {
            cache
        } else {
            &cfg.cache
        };
        base::ensure(cache, &cfg.model, &cfg.pretrain)
    }
}

impl Policy<Arith> for LmPolicy {
    type Scratch = LmScratch;

    /// The cached base model (pre-trained first when missing): every run of
    /// one config starts from the same weights, whatever its seed.
    fn init(_env: &Arith, cfg: &LmConfig, _seed: u64, cache: &Path) -> Result<LmPolicy> {
        <LmPolicy as Trainable>::check_config(cfg).map_err(anyhow::Error::msg)?;
        LmPolicy::base(cfg, cache)
    }

    fn prepare(_env: &Arith, cfg: &LmConfig, cache: &Path) -> Result<Option<PathBuf>> {
        <LmPolicy as Trainable>::check_config(cfg).map_err(anyhow::Error::msg)?;
        let base = LmPolicy::cached_base(cfg, cache)?;
        Ok(base.built.then_some(base.dir))
    }

    /// A one-layer model of width 16, pre-trained for 20 steps.
    fn quick_config() -> LmConfig {
        LmConfig {
            model: ModelConfig {
                d_model: 16,
                heads: 2,
                layers: 1,
                d_ff: 32,
                ..ModelConfig::default()
            },
            pretrain: PretrainConfig {
                steps: 20,
                batch: 8,
                warmup: 5,
                ..PretrainConfig::default()
            },
            cache: PathBuf::new(),
        }
    }

    fn load(_env: &Arith, dir: &Path) -> Result<LmPolicy> {
        Ok(LmPolicy { lm: Lm::load(dir)? })
    }

    fn act(
        &self,
        _env: &Arith,
        episodes: &[Episode],
        running: &[usize],
        _admissible: &[Vec<u32>],
        sampling: Sampling,
        rng: &mut ChaCha8Rng,
        s: &mut LmScratch,
        records: Option<&mut [LmRecord]>,
        choices: &mut Vec<Choice>,
    ) -> Result<()> {
        // The cache is valid while it has seen exactly what each running
        // episode wrote; otherwise (a new batch) it is rebuilt from the text.
        let valid = s.decoder.as_ref().is_some_and(|d| {
            d.fed().len() == episodes.len()
                && running
                    .iter()
                    .all(|&i| s.base[i] + d.fed()[i] == episodes[i].written().len())
        });
        if !valid {
            let texts: Vec<Vec<u32>> = episodes
                .iter()
                .map(|e| [&e.task().prompt[..], e.written()].concat())
                .collect();
            let refs: Vec<&[u32]> = texts.iter().map(Vec::as_slice).collect();
            s.decoder = Some(Decoder::new(&self.lm, &refs)?);
            s.base = episodes.iter().map(|e| e.written().len()).collect();
        }
        let Some(dec) = s.decoder.as_mut() else {
            bail!("no decoder");
        };
        dec.log_probs(running, sampling.temperature, &mut s.lp)?;
        choices.clear();
        s.tokens.clear();
        let v = self.lm.spec().vocab;
        for row in s.lp.chunks_exact(v) {
            let t = if sampling.greedy {
                policy::argmax(row)
            } else {
                policy::sample(row, rng)
            };
            // Padding, BOS and SEP have probability 0: every pick is admissible.
            let t = (t as u32).max(FIRST_WRITTEN);
            choices.push(Choice {
                slot: t - FIRST_WRITTEN,
                logp: row[t as usize],
            });
            s.tokens.push(t);
        }
        if let Some(records) = records {
            for (&i, &t) in running.iter().zip(&s.tokens) {
                let r = &mut records[i];
                if r.prompts.is_empty() {
                    r.prompts.push(episodes[i].task().prompt.clone());
                    r.completions.push(Vec::new());
                }
                if let Some(c) = r.completions.last_mut() {
                    c.push(t);
                }
            }
        }
        if dec.room() > 0 {
            dec.advance(&self.lm, running, &s.tokens)?;
        }
        Ok(())
    }
}
