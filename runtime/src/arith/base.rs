//! The base model: pre-trained once on the imperfect corpus ([`super::corpus`])
//! and cached on disk under a key of everything that determines it, so every
//! inner run of a bi-level run (and every `derl train` pointed at the same
//! cache) starts from the same weights without training them again.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use tch::nn::OptimizerConfig;

use super::corpus::{Corpus, StyleMix};
use super::lm::{Lm, LmSpec};
use super::problem::Problem;
use super::tokenizer::{self, BOS, SEP};

/// `[model]`: the architecture (the vocabulary is the tokenizer's).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Width of the residual stream.
    pub d_model: usize,
    /// Attention heads.
    pub heads: usize,
    /// Transformer blocks.
    pub layers: usize,
    /// MLP width.
    pub d_ff: usize,
    /// Positions (prompt + completion).
    pub max_len: usize,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            d_model: 64,
            heads: 4,
            layers: 2,
            d_ff: 192,
            max_len: 192,
        }
    }
}

impl ModelConfig {
    /// The full architecture.
    pub fn spec(&self) -> LmSpec {
        LmSpec {
            vocab: tokenizer::SIZE,
            d_model: self.d_model,
            heads: self.heads,
            layers: self.layers,
            d_ff: self.d_ff,
            max_len: self.max_len,
        }
    }
}

/// `[pretrain]`: how the base model is trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PretrainConfig {
    /// Seed of the initialisation and of the corpus' styles.
    pub seed: u64,
    /// Optimiser steps.
    pub steps: usize,
    /// Sequences per step.
    pub batch: usize,
    /// Peak AdamW learning rate (linear warm-up, cosine decay to a tenth).
    pub learning_rate: f64,
    /// Warm-up steps.
    pub warmup: usize,
    /// Distinct train problems in the corpus (cycled).
    pub problems: u64,
    /// Solution styles of the corpus.
    pub styles: StyleMix,
}

impl Default for PretrainConfig {
    fn default() -> Self {
        PretrainConfig {
            seed: 0,
            steps: 2000,
            batch: 32,
            learning_rate: 3e-3,
            warmup: 100,
            problems: 50_000,
            styles: StyleMix::default(),
        }
    }
}

impl PretrainConfig {
    /// Checks values the types cannot.
    pub fn validate(&self) -> Result<(), String> {
        if self.steps == 0 || self.batch == 0 || self.problems == 0 {
            return Err(
                "pretrain.steps, pretrain.batch and pretrain.problems must be at least 1".into(),
            );
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(format!(
                "pretrain.learning_rate must be > 0, got {}",
                self.learning_rate
            ));
        }
        self.styles.validate()
    }
}

/// What pre-training did (`base.json` in the cached model's directory).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PretrainReport {
    /// The architecture.
    pub model: ModelConfig,
    /// The recipe.
    pub pretrain: PretrainConfig,
    /// Weights.
    pub parameters: usize,
    /// Mean loss over the last tenth of steps.
    pub final_loss: f64,
    /// Wall seconds.
    pub seconds: f64,
}

/// The prompt the model reads: `<bos> problem <sep>`.
pub fn prompt(p: &Problem) -> Vec<u32> {
    let mut v = Vec::with_capacity(p.tokens.len() + 2);
    v.push(BOS);
    v.extend_from_slice(&p.tokens);
    v.push(SEP);
    v
}

/// Pre-trains a base model; `progress(step, loss)` is called every step.
pub fn pretrain(
    model: &ModelConfig,
    cfg: &PretrainConfig,
    mut progress: impl FnMut(usize, f64),
) -> Result<(Lm, PretrainReport)> {
    let t = Instant::now();
    let spec = model.spec();
    spec.validate().map_err(anyhow::Error::msg)?;
    cfg.validate().map_err(anyhow::Error::msg)?;
    let lm = Lm::new(spec, super::problem::splitmix(cfg.seed ^ 0x6261_7365));
    let mut opt = tch::nn::AdamW::default()
        .build(lm.var_store(), cfg.learning_rate)
        .context("building the optimiser")?;
    let mut corpus = Corpus::new(
        cfg.styles.clone(),
        cfg.problems,
        super::problem::splitmix(cfg.seed ^ 0x636f_7270),
    );
    let mut tail = Vec::new();
    for step in 0..cfg.steps {
        let lr = if step < cfg.warmup {
            cfg.learning_rate * (step + 1) as f64 / cfg.warmup as f64
        } else {
            let x = (step - cfg.warmup) as f64 / (cfg.steps - cfg.warmup).max(1) as f64;
            cfg.learning_rate * (0.1 + 0.9 * 0.5 * (1.0 + (std::f64::consts::PI * x).cos()))
        };
        opt.set_lr(lr);
        let mut prompts = Vec::with_capacity(cfg.batch);
        let mut sols = Vec::with_capacity(cfg.batch);
        for _ in 0..cfg.batch {
            let (p, s, _) = corpus.draw();
            prompts.push(prompt(&p));
            sols.push(s);
        }
        let pr: Vec<&[u32]> = prompts.iter().map(Vec::as_slice).collect();
        let so: Vec<&[u32]> = sols.iter().map(Vec::as_slice).collect();
        let loss = lm.nll(&pr, &so)?;
        opt.zero_grad();
        loss.backward();
        opt.clip_grad_norm(1.0);
        opt.step();
        let l = loss.double_value(&[]);
        if !l.is_finite() {
            anyhow::bail!(
                "pre-training diverged at step {step} (loss {l}); lower pretrain.learning_rate"
            );
        }
        if step >= cfg.steps - cfg.steps.div_ceil(10) {
            tail.push(l);
        }
        progress(step, l);
    }
    let report = PretrainReport {
        model: model.clone(),
        pretrain: cfg.clone(),
        parameters: lm.parameters(),
        final_loss: tail.iter().sum::<f64>() / tail.len().max(1) as f64,
        seconds: t.elapsed().as_secs_f64(),
    };
    Ok((lm, report))
}

/// The report file inside a cached base model's directory.
pub const REPORT_FILE: &str = "base.json";

/// The cache directory of the base model for `(model, cfg)` under `cache`:
/// `cache/base-<hash of both>`.
pub fn cache_dir(cache: &Path, model: &ModelConfig, cfg: &PretrainConfig) -> PathBuf {
    let key = serde_json::to_string(&(model, cfg)).unwrap_or_default();
    let h = key.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    cache.join(format!("base-{h:016x}"))
}

/// A cached base model, as [`ensure`] found or built it.
#[derive(Debug, Clone)]
pub struct Cached {
    /// Its directory (`cache/base-<hash>`).
    pub dir: PathBuf,
    /// Its pre-training report.
    pub report: PretrainReport,
    /// Whether this call pre-trained it (the cache did not hold it).
    pub built: bool,
}

/// The cached base model's directory, pre-training it first when missing.
/// Inner runs of one process that ask at once train it once (the others wait);
/// the directory appears complete or not at all (renamed into place).
pub fn ensure(cache: &Path, model: &ModelConfig, cfg: &PretrainConfig) -> Result<Cached> {
    static LOCKS: OnceLock<Mutex<HashMap<PathBuf, Arc<Mutex<()>>>>> = OnceLock::new();
    let dir = cache_dir(cache, model, cfg);
    let lock = {
        let mut m = LOCKS
            .get_or_init(Default::default)
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        m.entry(dir.clone()).or_default().clone()
    };
    let _guard = lock.lock().unwrap_or_else(|e| e.into_inner());
    let report_path = dir.join(REPORT_FILE);
    if let Ok(text) = std::fs::read_to_string(&report_path)
        && let Ok(report) = serde_json::from_str::<PretrainReport>(&text)
    {
        return Ok(Cached {
            dir,
            report,
            built: false,
        });
    }
    let (lm, report) = pretrain(model, cfg, |_, _| {})?;
    let tmp = dir.with_extension(format!("tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    lm.save(&tmp)?;
    std::fs::write(
        tmp.join(REPORT_FILE),
        serde_json::to_string_pretty(&report)?,
    )
    .with_context(|| format!("writing {}", tmp.join(REPORT_FILE).display()))?;
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::rename(&tmp, &dir)
        .with_context(|| format!("moving the base model into {}", dir.display()))?;
    Ok(Cached {
        dir,
        report,
        built: true,
    })
}
