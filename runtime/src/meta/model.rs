//! The Meta-Optimizer's network: a one-layer GRU language model over the
//! automaton's vocabulary, conditioned on the domain through its initial
//! hidden state, and a hand-written Adam whose moments can be checkpointed.
//!
//! The GRU cell is written out (not `tch::nn::gru`) so that sampling one token
//! at a time and scoring whole sequences run exactly the same arithmetic, and
//! so that every weight is initialised from the run's seed, never from
//! libtorch's global generator (which parallel inner runs share).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor, nn};

/// Sizes of the network (stored next to the weights).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelSpec {
    /// Vocabulary size (the automaton's, EOS included); BOS is one more id.
    pub vocab: usize,
    /// Token embedding width.
    pub embed: usize,
    /// GRU hidden width.
    pub hidden: usize,
    /// Known domains, in order: index `d` conditions on `domains[d]`.
    pub domains: Vec<String>,
}

/// The Meta-Optimizer's causal language model.
pub struct MetaModel {
    vs: nn::VarStore,
    spec: ModelSpec,
    emb: Tensor,
    dom: Tensor,
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
    w_out: Tensor,
    b_out: Tensor,
}

impl std::fmt::Debug for MetaModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MetaModel")
            .field("spec", &self.spec)
            .finish_non_exhaustive()
    }
}

/// File names of a saved model.
pub const MODEL_WEIGHTS: &str = "meta.safetensors";
/// The spec next to the weights.
pub const MODEL_SPEC: &str = "meta.json";

impl MetaModel {
    /// A fresh model with weights drawn from `seed` alone.
    pub fn new(spec: ModelSpec, seed: u64) -> MetaModel {
        let vs = nn::VarStore::new(Device::Cpu);
        let root = vs.root();
        let (v, e, h, d) = (
            spec.vocab as i64,
            spec.embed as i64,
            spec.hidden as i64,
            spec.domains.len().max(1) as i64,
        );
        let z = nn::Init::Const(0.0);
        let m = MetaModel {
            emb: root.var("emb", &[v + 1, e], z),
            dom: root.var("dom", &[d, h], z),
            w_ih: root.var("w_ih", &[e, 3 * h], z),
            w_hh: root.var("w_hh", &[h, 3 * h], z),
            b_ih: root.var("b_ih", &[3 * h], z),
            b_hh: root.var("b_hh", &[3 * h], z),
            w_out: root.var("w_out", &[h, v], z),
            b_out: root.var("b_out", &[v], z),
            vs,
            spec,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut vars: Vec<(String, Tensor)> = m.vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        tch::no_grad(|| {
            for (name, var) in &mut vars {
                let shape = var.size();
                let n: i64 = shape.iter().product();
                let bound = match name.as_str() {
                    "b_ih" | "b_hh" | "b_out" => 0.0,
                    "emb" | "dom" => 0.5,
                    // The output layer starts small: the first model is close
                    // to uniform over what the mask allows.
                    "w_out" => 0.1 / (shape[0] as f32).sqrt(),
                    _ => 1.0 / (shape[0] as f32).sqrt(),
                };
                let vals: Vec<f32> = (0..n)
                    .map(|_| {
                        if bound == 0.0 {
                            0.0
                        } else {
                            rng.random_range(-bound..bound)
                        }
                    })
                    .collect();
                var.copy_(&Tensor::from_slice(&vals).view(shape.as_slice()));
            }
        });
        m
    }

    /// The sizes.
    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// The id fed before the first token.
    pub fn bos(&self) -> i64 {
        self.spec.vocab as i64
    }

    /// The variables (for the optimiser and checkpoints).
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// A frozen copy: the KL reference of the outer GRPO.
    pub fn frozen_copy(&self) -> Result<MetaModel> {
        let mut m = MetaModel::new(self.spec.clone(), 0);
        m.vs.copy(&self.vs)
            .context("copying Meta-Optimizer weights")?;
        m.vs.freeze();
        Ok(m)
    }

    /// Stops gradients to every weight (a loaded KL reference).
    pub fn freeze(&mut self) {
        self.vs.freeze();
    }

    /// The initial hidden state for `batch` rows of domain `domain`, `[B, H]`.
    pub fn initial(&self, domain: usize, batch: usize) -> Tensor {
        self.dom
            .get(domain as i64)
            .tanh()
            .unsqueeze(0)
            .expand([batch as i64, self.spec.hidden as i64], false)
    }

    /// One GRU step: feeds `tokens` (`[B]`, int64) in state `h` (`[B, H]`);
    /// returns the next state and the logits of the following token `[B, V]`.
    pub fn step(&self, tokens: &Tensor, h: &Tensor) -> (Tensor, Tensor) {
        let x = self.emb.index_select(0, tokens);
        let gi = x.matmul(&self.w_ih) + &self.b_ih;
        let gh = h.matmul(&self.w_hh) + &self.b_hh;
        let gi = gi.chunk(3, 1);
        let gh = gh.chunk(3, 1);
        let r = (&gi[0] + &gh[0]).sigmoid();
        let z = (&gi[1] + &gh[1]).sigmoid();
        let n = (&gi[2] + r * &gh[2]).tanh();
        let h2: Tensor = (1.0 - &z) * n + z * h;
        let logits = h2.matmul(&self.w_out) + &self.b_out;
        (h2, logits)
    }

    /// Teacher-forced log-probabilities of `targets` (`[B, T]`, int64) under
    /// the masked, tempered, renormalised distribution: `mask_add` (`[B, T, V]`)
    /// is 0 where the automaton allows a token and a large negative number
    /// where it does not. Returns `[B, T]`.
    pub fn sequence_logp(
        &self,
        domain: usize,
        targets: &Tensor,
        mask_add: &Tensor,
        temperature: f64,
    ) -> Tensor {
        let size = targets.size();
        let (b, t) = (size[0], size[1]);
        let mut h = self.initial(domain, b as usize);
        let mut input = Tensor::full([b], self.bos(), (Kind::Int64, Device::Cpu));
        let mut out = Vec::with_capacity(t as usize);
        for i in 0..t {
            let (h2, logits) = self.step(&input, &h);
            h = h2;
            let lp = (logits / temperature + mask_add.select(1, i)).log_softmax(-1, Kind::Float);
            let tgt = targets.select(1, i);
            out.push(lp.gather(1, &tgt.unsqueeze(1), false).squeeze_dim(1));
            input = tgt;
        }
        Tensor::stack(&out, 1)
    }

    /// Writes weights and spec into `dir` (atomically per file).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        crate::outer::fsx::write_atomic(
            &dir.join(MODEL_SPEC),
            serde_json::to_string_pretty(&self.spec)?.as_bytes(),
        )?;
        // tch picks the format from the extension: the temporary name must
        // still end in `.safetensors`.
        let tmp = dir.join(format!(".tmp.{MODEL_WEIGHTS}"));
        self.vs
            .save(&tmp)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, dir.join(MODEL_WEIGHTS))
            .with_context(|| format!("renaming {}", tmp.display()))
    }

    /// Loads a model written by [`MetaModel::save`].
    pub fn load(dir: &Path) -> Result<MetaModel> {
        let p = dir.join(MODEL_SPEC);
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let spec: ModelSpec = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a Meta-Optimizer spec", p.display()))?;
        if spec.vocab == 0 || spec.embed == 0 || spec.hidden == 0 {
            bail!("{}: sizes must be positive", p.display());
        }
        let mut m = MetaModel::new(spec, 0);
        let w = dir.join(MODEL_WEIGHTS);
        m.vs.load(&w)
            .with_context(|| format!("reading {}", w.display()))?;
        Ok(m)
    }
}

/// Adam written out so that its moments and step count can be checkpointed
/// (tch's optimiser does not expose its state), making a resumed run continue
/// with exactly the optimiser an uninterrupted one would have.
pub struct Adam {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    step: i64,
    names: Vec<String>,
    params: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

impl Adam {
    /// Adam over every trainable variable of `vs`.
    pub fn new(vs: &nn::VarStore, lr: f64) -> Adam {
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let m = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let v = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let (names, params) = vars.into_iter().unzip();
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            names,
            params,
            m,
            v,
        }
    }

    /// Zeroes the gradients.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
    }

    /// Clips the global gradient norm to `max_norm` (0 disables) and takes one step.
    pub fn step(&mut self, max_norm: f64) {
        tch::no_grad(|| {
            let grads: Vec<Tensor> = self.params.iter().map(Tensor::grad).collect();
            let scale = if max_norm > 0.0 {
                let sq: f64 = grads
                    .iter()
                    .filter(|g| g.defined())
                    .map(|g| g.square().sum(Kind::Double).double_value(&[]))
                    .sum();
                let norm = sq.sqrt();
                if norm > max_norm {
                    max_norm / (norm + 1e-6)
                } else {
                    1.0
                }
            } else {
                1.0
            };
            self.step += 1;
            let bc1 = 1.0 - self.beta1.powi(self.step as i32);
            let bc2 = 1.0 - self.beta2.powi(self.step as i32);
            for (i, g) in grads.iter().enumerate() {
                if !g.defined() {
                    continue;
                }
                let g = g * scale;
                let m = &mut self.m[i];
                let _ = m.g_mul_scalar_(self.beta1);
                let _ = m.g_add_(&(&g * (1.0 - self.beta1)));
                let v = &mut self.v[i];
                let _ = v.g_mul_scalar_(self.beta2);
                let _ = v.g_add_(&(g.square() * (1.0 - self.beta2)));
                let upd = (&self.m[i] / bc1) / ((&self.v[i] / bc2).sqrt() + self.eps) * self.lr;
                let _ = self.params[i].g_sub_(&upd);
            }
        });
    }

    /// Writes the moments and step count (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut named: Vec<(String, Tensor)> = Vec::new();
        for (i, n) in self.names.iter().enumerate() {
            named.push((format!("m.{n}"), self.m[i].shallow_clone()));
            named.push((format!("v.{n}"), self.v[i].shallow_clone()));
        }
        named.push((
            "step".into(),
            Tensor::from_slice(&[self.step]).to_kind(Kind::Int64),
        ));
        let tmp = path.with_extension("tmp");
        Tensor::write_safetensors(&named, &tmp)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("renaming {}", tmp.display()))
    }

    /// Restores the moments and step count written by [`Adam::save`].
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let named: BTreeMap<String, Tensor> = Tensor::read_safetensors(path)
            .with_context(|| format!("reading {}", path.display()))?
            .into_iter()
            .collect();
        let get = |k: &str| {
            named
                .get(k)
                .with_context(|| format!("{}: missing `{k}`", path.display()))
        };
        tch::no_grad(|| -> Result<()> {
            for (i, n) in self.names.iter().enumerate() {
                self.m[i].copy_(get(&format!("m.{n}"))?);
                self.v[i].copy_(get(&format!("v.{n}"))?);
            }
            Ok(())
        })?;
        self.step = get("step")?.int64_value(&[0]);
        Ok(())
    }
}
