//! Word problems and their splits, deterministic from `(split, index)`.
//!
//! A problem is a little story about one person's stock of things: a start
//! quantity, then one sentence per arithmetic step, then the question. Two
//! tiers, after the paper's two benchmarks:
//!
//! | tier   | steps | start | `+ −` operands | `× ÷` by | values | distractors |
//! |--------|-------|-------|----------------|---------|--------|-------------|
//! | `gsm`  | 2–4   | 2–9   | ≤ 9            | 2–3     | ≤ 99   | none        |
//! | `math` | 4–6   | 10–50 | ≤ 30           | 2–5     | ≤ 300  | 1–2         |
//!
//! A distractor is a quantity the question does not ask about: another
//! person's stock or change, or the same person's stock of another thing.
//! Every intermediate value is a positive integer and every division is
//! exact. The reference answer comes from the generator's own steps;
//! [`solve`] re-reads the text with an independent parser and a test checks
//! that both agree on every split.
//!
//! Splits are disjoint twice over: each split draws from its own seed stream,
//! and a problem's text hash puts it in exactly one bucket (train 15/20,
//! validation 2/20, test 3/20), so no test problem's text is ever trained on.

use std::fmt;
use std::str::FromStr;

use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::tokenizer::{self, known};

/// The largest value any step may produce.
pub const MAX_VALUE: i64 = 300;

/// The difficulty tier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tier {
    /// GSM8K-like: 2–4 steps over small integers.
    Gsm,
    /// MATH-like: more steps, larger numbers, every operation, distractors.
    Math,
}

impl Tier {
    /// Both tiers.
    pub const ALL: [Tier; 2] = [Tier::Gsm, Tier::Math];
    /// Their names: the families train and validation draw from.
    pub const NAMES: [&'static str; 2] = [Tier::ALL[0].name(), Tier::ALL[1].name()];

    /// The tier's name.
    pub const fn name(self) -> &'static str {
        match self {
            Tier::Gsm => "gsm",
            Tier::Math => "math",
        }
    }
}

/// The splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Split {
    /// Both tiers, as the paper trains on MATH + GSM8K.
    #[serde(rename = "train")]
    Train,
    /// Both tiers: the score DERL's outer loop optimises.
    #[serde(rename = "validation")]
    Validation,
    /// Test, GSM tier.
    #[serde(rename = "test-gsm")]
    TestGsm,
    /// Test, MATH tier.
    #[serde(rename = "test-math")]
    TestMath,
}

impl Split {
    /// Every split.
    pub const ALL: [Split; 4] = [
        Split::Train,
        Split::Validation,
        Split::TestGsm,
        Split::TestMath,
    ];
    /// The test splits, in report order.
    pub const TESTS: [Split; 2] = [Split::TestGsm, Split::TestMath];

    /// The split's name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::TestGsm => "test-gsm",
            Split::TestMath => "test-math",
        }
    }

    fn salt(self) -> u64 {
        match self {
            Split::Train => 0x7472_6169_6e00,
            Split::Validation => 0x7661_6c69_6400,
            Split::TestGsm => 0x7465_7374_6700,
            Split::TestMath => 0x7465_7374_6d00,
        }
    }

    /// Text-hash buckets (of 20) this split may hold.
    fn buckets(self) -> std::ops::Range<u64> {
        match self {
            Split::Train => 0..15,
            Split::Validation => 15..17,
            Split::TestGsm | Split::TestMath => 17..20,
        }
    }

    /// The tier of problem `index` (train and validation alternate by a hash).
    fn tier(self, index: u64) -> Tier {
        match self {
            Split::TestGsm => Tier::Gsm,
            Split::TestMath => Tier::Math,
            Split::Train | Split::Validation => {
                if splitmix(self.salt() ^ 0x7469_6572 ^ splitmix(index)) & 1 == 0 {
                    Tier::Gsm
                } else {
                    Tier::Math
                }
            }
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Split, String> {
        Split::ALL
            .into_iter()
            .find(|x| x.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                format!("unknown split `{s}`; expected train, validation, test-gsm or test-math")
            })
    }
}

/// An arithmetic operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Op {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/` (exact)
    Div,
}

impl Op {
    /// Every operation, in token order.
    pub const ALL: [Op; 4] = [Op::Add, Op::Sub, Op::Mul, Op::Div];

    /// The operator's token.
    pub fn token(self) -> u32 {
        tokenizer::PLUS + self as u32
    }

    /// The operation a token stands for.
    pub fn from_token(t: u32) -> Option<Op> {
        Op::ALL
            .get(t.checked_sub(tokenizer::PLUS)? as usize)
            .copied()
    }

    /// `a op b`, `None` when it is not a whole number (division) or overflows.
    pub fn apply(self, a: i64, b: i64) -> Option<i64> {
        match self {
            Op::Add => a.checked_add(b),
            Op::Sub => a.checked_sub(b),
            Op::Mul => a.checked_mul(b),
            Op::Div => (b != 0 && a % b == 0).then(|| a / b),
        }
    }
}

/// One step of a worked solution: `lhs op rhs = result`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Step {
    /// The running value before the step.
    pub lhs: i64,
    /// The operation.
    pub op: Op,
    /// The quantity the sentence gives.
    pub rhs: i64,
    /// The running value after the step.
    pub result: i64,
}

/// One word problem.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Problem {
    /// Its split.
    pub split: Split,
    /// Its index in the split.
    pub index: u64,
    /// Its tier.
    pub tier: Tier,
    /// The problem as tokens (no specials).
    pub tokens: Vec<u32>,
    /// The start quantity.
    pub start: i64,
    /// The reference steps, in order.
    pub steps: Vec<Step>,
    /// Quantities in the text that the answer does not depend on.
    pub distractors: Vec<i64>,
    /// The reference answer.
    pub answer: i64,
}

impl Problem {
    /// The problem as text.
    pub fn text(&self) -> String {
        tokenizer::decode(&self.tokens)
    }

    /// The reference worked solution: `a op b = c ; … ; \boxed{answer}` (no EOS).
    pub fn solution(&self) -> Vec<u32> {
        write_solution(&self.steps, Some(self.answer))
    }

    /// The reference solution as a model writes it: terminated by EOS.
    pub fn reference_completion(&self) -> Vec<u32> {
        let mut s = self.solution();
        s.push(tokenizer::EOS);
        s
    }
}

/// Writes `steps` as `a op b = c ;` each, then `\boxed{answer}` when given.
pub fn write_solution(steps: &[Step], answer: Option<i64>) -> Vec<u32> {
    let mut out = Vec::new();
    for s in steps {
        tokenizer::push_number(&mut out, s.lhs);
        out.push(s.op.token());
        tokenizer::push_number(&mut out, s.rhs);
        out.push(tokenizer::EQUALS);
        tokenizer::push_number(&mut out, s.result);
        out.push(tokenizer::STEP);
    }
    if let Some(a) = answer {
        out.push(tokenizer::BOXED);
        tokenizer::push_number(&mut out, a);
        out.push(tokenizer::CLOSE);
    }
    out
}

const PEOPLE: [&str; 4] = ["tom", "ann", "sam", "mia"];
const THINGS: [&str; 6] = ["apples", "coins", "books", "cards", "pens", "eggs"];
const ADD_VERBS: [&str; 3] = ["buys", "finds", "gets"];
const SUB_VERBS: [&str; 3] = ["sells", "loses", "gives"];

/// Problem `index` of `split`: a pure function of the pair.
pub fn generate(split: Split, index: u64) -> Problem {
    let tier = split.tier(index);
    let base = splitmix(split.salt() ^ splitmix(index));
    for attempt in 0u64.. {
        let mut rng = ChaCha8Rng::seed_from_u64(splitmix(base ^ attempt));
        let p = build(split, index, tier, &mut rng);
        if split.buckets().contains(&bucket(&p.tokens)) {
            return p;
        }
    }
    unreachable!("a bucket is hit with probability >= 2/20 per attempt")
}

/// The text-hash bucket (of 20) of a problem.
fn bucket(tokens: &[u32]) -> u64 {
    let h = tokens.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &t| {
        (h ^ u64::from(t)).wrapping_mul(0x0100_0000_01b3)
    });
    splitmix(h) % 20
}

/// A story sentence that changes the subject's stock.
fn push_step(out: &mut Vec<u32>, who: &str, op: Op, rhs: i64, rng: &mut ChaCha8Rng) {
    let w = |s: &str| known(s);
    match op {
        Op::Add => {
            out.extend([w(who), w(pick(&ADD_VERBS, rng))]);
            tokenizer::push_number(out, rhs);
            out.push(w("more"));
        }
        Op::Sub => {
            out.extend([w(who), w(pick(&SUB_VERBS, rng))]);
            tokenizer::push_number(out, rhs);
            out.push(w("away"));
        }
        Op::Mul => {
            out.extend([w(who), w("has")]);
            tokenizer::push_number(out, rhs);
            out.extend([w("times"), w("as"), w("many"), w("now")]);
        }
        Op::Div => {
            out.extend([w(who), w("splits"), w("them"), w("into")]);
            tokenizer::push_number(out, rhs);
            out.push(w("bags"));
        }
    }
    out.push(w("."));
}

/// Someone other than `who`.
fn other_person(who: &str, rng: &mut ChaCha8Rng) -> &'static str {
    let i = PEOPLE.iter().position(|p| *p == who).unwrap_or(0);
    PEOPLE[(i + rng.random_range(1..PEOPLE.len())) % PEOPLE.len()]
}

fn pick<'a>(xs: &[&'a str], rng: &mut ChaCha8Rng) -> &'a str {
    xs.choose(rng).copied().unwrap_or(xs[0])
}

/// The numbers of a tier.
struct Limits {
    steps: std::ops::RangeInclusive<usize>,
    start: std::ops::RangeInclusive<i64>,
    /// Largest operand of `+` and `-`.
    operand: i64,
    /// Largest factor or divisor.
    factor: i64,
    /// Largest value any step may produce.
    value: i64,
    distractors: std::ops::RangeInclusive<usize>,
}

impl Tier {
    fn limits(self) -> Limits {
        match self {
            Tier::Gsm => Limits {
                steps: 2..=4,
                start: 2..=9,
                operand: 9,
                factor: 3,
                value: 99,
                distractors: 0..=0,
            },
            Tier::Math => Limits {
                steps: 4..=6,
                start: 10..=50,
                operand: 30,
                factor: 5,
                value: MAX_VALUE,
                distractors: 1..=2,
            },
        }
    }
}

/// Draws one step from `value`, or `None` when the drawn operation has no
/// valid operand here (the caller draws again).
fn draw_step(value: i64, l: &Limits, rng: &mut ChaCha8Rng) -> Option<Step> {
    let op = Op::ALL[rng.random_range(0..4)];
    let rhs = match op {
        Op::Add if value < l.value => rng.random_range(1..=l.operand.min(l.value - value)),
        Op::Sub if value >= 2 => rng.random_range(1..=l.operand.min(value - 1)),
        Op::Mul if value * 2 <= l.value => rng.random_range(2..=l.factor.min(l.value / value)),
        Op::Div => {
            let ds: Vec<i64> = (2..=l.factor).filter(|d| value % d == 0).collect();
            *ds.choose(rng)?
        }
        _ => return None,
    };
    let result = op.apply(value, rhs)?;
    (1..=l.value).contains(&result).then_some(Step {
        lhs: value,
        op,
        rhs,
        result,
    })
}

fn build(split: Split, index: u64, tier: Tier, rng: &mut ChaCha8Rng) -> Problem {
    let l = tier.limits();
    let n_steps = rng.random_range(l.steps.clone());
    let start = rng.random_range(l.start.clone());
    let n_distractors = rng.random_range(l.distractors.clone());
    let who = pick(&PEOPLE, rng);
    let thing = pick(&THINGS, rng);
    let mut steps = Vec::with_capacity(n_steps);
    let mut value = start;
    while steps.len() < n_steps {
        if let Some(s) = draw_step(value, &l, rng) {
            value = s.result;
            steps.push(s);
        }
    }
    // Sentences: the start, the steps, distractors inserted at random places.
    let mut sentences: Vec<Vec<u32>> = Vec::new();
    let mut first = vec![known(who), known("has")];
    tokenizer::push_number(&mut first, start);
    first.extend([known(thing), known(".")]);
    sentences.push(first);
    for s in &steps {
        let mut out = Vec::new();
        push_step(&mut out, who, s.op, s.rhs, rng);
        sentences.push(out);
    }
    let mut distractors = Vec::new();
    for _ in 0..n_distractors {
        let mut out = Vec::new();
        let q = rng.random_range(2..=l.operand.max(9));
        match rng.random_range(0..3) {
            0 => {
                // Another person's stock of the same thing.
                out.extend([known(other_person(who, rng)), known("has")]);
                tokenizer::push_number(&mut out, q);
                out.extend([known(thing), known(".")]);
            }
            1 => {
                // Another person's change.
                let other = other_person(who, rng);
                push_step(&mut out, other, Op::ALL[rng.random_range(0..2)], q, rng);
            }
            _ => {
                // The subject's stock of another thing.
                let i = THINGS.iter().position(|t| *t == thing).unwrap_or(0);
                let other = THINGS[(i + 1 + rng.random_range(0..5)) % 6];
                out.extend([known(who), known("also"), known("has")]);
                tokenizer::push_number(&mut out, q);
                out.extend([known(other), known(".")]);
            }
        }
        distractors.push(q);
        // After the first sentence, before the question.
        let at = rng.random_range(1..=sentences.len());
        sentences.insert(at, out);
    }
    let mut tokens: Vec<u32> = sentences.concat();
    tokens.extend(
        ["how", "many", thing, "does", who, "have", "now", "?"]
            .iter()
            .map(|w| known(w)),
    );
    Problem {
        split,
        index,
        tier,
        tokens,
        start,
        answer: value,
        steps,
        distractors,
    }
}

/// Solves a problem from its text alone (the verifier of the generator): the
/// question names the person and the thing; sentences about them set or change
/// the stock, every other sentence is ignored. `None` when the text does not
/// read as a problem.
pub fn solve(tokens: &[u32]) -> Option<i64> {
    let text = tokenizer::decode(tokens);
    let sentences: Vec<Vec<&str>> = text
        .split(['.', '?'])
        .map(|s| s.split_whitespace().collect::<Vec<_>>())
        .filter(|s| !s.is_empty())
        .collect();
    let question = sentences.last()?;
    // how many THING does WHO have now
    let (thing, who) = match question.as_slice() {
        ["how", "many", thing, "does", who, "have", "now"] => (*thing, *who),
        _ => return None,
    };
    let num = |s: &str| s.parse::<i64>().ok();
    let mut value: Option<i64> = None;
    for s in &sentences[..sentences.len() - 1] {
        match s.as_slice() {
            [p, "has", n, t] if *p == who && *t == thing => value = Some(num(n)?),
            [_, "has", _, _] | [_, "also", "has", _, _] => {}
            [p, verb, n, "more"] if *p == who && ADD_VERBS.contains(verb) => {
                value = Some(value? + num(n)?)
            }
            [p, verb, n, "away"] if *p == who && SUB_VERBS.contains(verb) => {
                value = Some(value? - num(n)?)
            }
            [p, "has", n, "times", "as", "many", "now"] if *p == who => {
                value = Some(value? * num(n)?)
            }
            [p, "splits", "them", "into", n, "bags"] if *p == who => {
                value = Some(Op::Div.apply(value?, num(n)?)?)
            }
            [p, _, _, "more" | "away"] if *p != who => {}
            _ => return None,
        }
    }
    value
}

/// SplitMix64 finaliser: spreads nearby integers over the whole seed space.
pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn generation_is_deterministic_per_split_and_index() {
        for split in Split::ALL {
            for i in 0..100 {
                assert_eq!(generate(split, i), generate(split, i));
            }
            assert_ne!(generate(split, 0).tokens, generate(split, 1).tokens);
        }
    }

    #[test]
    fn answers_are_verified_by_an_independent_reading_of_the_text() {
        for split in Split::ALL {
            for i in 0..2000 {
                let p = generate(split, i);
                assert_eq!(
                    solve(&p.tokens),
                    Some(p.answer),
                    "{split} {i}: {}",
                    p.text()
                );
                let mut v = p.start;
                for s in &p.steps {
                    assert_eq!(s.lhs, v);
                    assert_eq!(s.op.apply(s.lhs, s.rhs), Some(s.result));
                    assert!((1..=MAX_VALUE).contains(&s.result));
                    v = s.result;
                }
                assert_eq!(v, p.answer);
                // The reference solution scores full marks on every primitive.
                let g = super::super::score::primitives(&p, &p.reference_completion());
                assert_eq!(g.values(), [1.0 + 1e-6; 4], "{}", p.text());
            }
        }
    }

    #[test]
    fn tiers_follow_their_specification() {
        let mut seen = HashSet::new();
        for i in 0..1000 {
            let g = generate(Split::TestGsm, i);
            assert!((2..=4).contains(&g.steps.len()) && g.distractors.is_empty());
            assert!(g.start <= 9 && g.steps.iter().all(|s| s.rhs <= 9 && s.result <= 99));
            let m = generate(Split::TestMath, i);
            assert!((4..=6).contains(&m.steps.len()));
            assert!((1..=2).contains(&m.distractors.len()));
            seen.extend(m.steps.iter().map(|s| s.op));
            let t = generate(Split::Train, i).tier;
            seen.insert(if t == Tier::Gsm { Op::Add } else { Op::Sub });
        }
        assert_eq!(seen.len(), 4, "every operation occurs in the MATH tier");
        let tiers: HashSet<Tier> = (0..50)
            .map(|i| generate(Split::Validation, i).tier)
            .collect();
        assert_eq!(tiers.len(), 2, "validation mixes both tiers");
    }

    #[test]
    fn splits_are_disjoint_in_text() {
        let train: HashSet<Vec<u32>> = (0..20_000)
            .map(|i| generate(Split::Train, i).tokens)
            .collect();
        for split in [Split::Validation, Split::TestGsm, Split::TestMath] {
            for i in 0..2000 {
                assert!(
                    !train.contains(&generate(split, i).tokens),
                    "{split} {i} is a train problem"
                );
            }
        }
        assert_eq!("test-math".parse::<Split>(), Ok(Split::TestMath));
        assert!("L0".parse::<Split>().unwrap_err().contains("test-gsm"));
    }
}
