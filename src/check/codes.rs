//! Every diagnostic code of the project and its explanation (`derlc explain`).
//!
//! The texts follow one shape: what the code means, why it matters for RL
//! training, and how to fix it, with an example. A test
//! (`tests/check_explain.rs`) scans `src/` for every code a diagnostic is
//! created with and fails when one is missing here.

/// `(code, explanation)` for every code, front end and checker, sorted by code.
pub const CODES: &[(&str, &str)] = &[
    (
        "amplification",
        "warning[amplification]: the reward is very sensitive to an input.

The checker bounds |∂reward/∂x| for every primitive x over its whole declared
range, by interval arithmetic on derivatives. This lint fires when the bound
exceeds the threshold (100 by default). The typical cause is a denominator that
can get tiny: in the paper_math domain every g is >= 1e-6, so `/(g3 + g4)` can
multiply its numerator by 500000.

Why it matters: GRPO normalizes rewards within a group of samples. If a change
of 1e-6 in one input moves the reward more than everything else, the advantage
of each trajectory is decided by noise in that input and the policy learns to
chase it.

How to fix: keep denominators away from 0 (`x / (y + 0.1)`), scale large
weights down, or bound the term (`clamp(x / y, 0, 10)`). The bound is an
over-approximation: when variables repeat it can be loose (see
docs/checker.md).

Example:
    (g1 * 0.5 + g2 * 0.3) / (g3 + g4)         // warns
    (g1 * 0.5 + g2 * 0.3) / (g3 + g4 + 0.5)   // fine",
    ),
    (
        "anti-aligned",
        "warning[anti-aligned]: the reward can decrease when the outcome increases.

The domain marks one primitive as the `outcome` (success). The checker tries to
prove that the reward never decreases when only the outcome grows (its
derivative is >= 0 everywhere and no condition jumps on it). When it cannot, it
searches for two trajectories that differ only in the outcome, the better one
scoring lower, and reports them once the interpreter confirms it.

Why it matters: such a reward pays the policy to fail in some states; GRPO
follows the gradient of the reward, not your intent.

How to fix: give the outcome a non-negative weight and do not subtract or divide
by terms that grow with it.

Example:
    success * (1 - steps_used) - success   // warns: never positive in success
    success * (1.5 - steps_used)           // fine",
    ),
    (
        "bad-horizon",
        "error[bad-horizon]: a `horizon` must be a whole number of steps from 1 to 1000000.

A domain's `horizon N;` says no trajectory has more than N steps. The checker
uses it to bound `sum` reductions and window sizes; the runtime rejects longer
trajectories.

How to fix: write a positive integer, e.g. `horizon 50;`.",
    ),
    (
        "bad-number",
        "error[bad-number]: a number literal does not fit an f64.

Every value in the language is an f64; a literal such as `1e400` would be
infinite, and an infinite constant makes every bound meaningless. A literal
such as `1e-400` would silently become 0, which is rarely what was meant (a
`1 / 1e-400` would then be a division by zero nobody wrote).

How to fix: write a finite number (|x| < 1.8e308), and `0` for zero (the
smallest non-zero f64 is about 5e-324). Rewards of that size are rejected
anyway (see `unbounded`).",
    ),
    (
        "bad-range",
        "error[bad-range]: a declared range is empty or not finite.

`primitive x: [lo, hi];` and `signal s: [lo, hi];` promise that every value lies
in [lo, hi]. The checker's proofs start from these ranges, and the interpreter
and the JIT reject data outside them. A range with lo > hi contains nothing, and
an infinite bound would make every proof fail.

How to fix: write the lower bound first, with finite constants: `[0, 1]`.",
    ),
    (
        "bad-window",
        "error[bad-window]: `frac(a, b)` must satisfy 0 <= a <= b <= 1.

`frac(a, b)` selects the steps floor(a*T) .. floor(b*T) of a trajectory of T
steps. Bounds outside [0, 1] or in the wrong order select nothing meaningful.

How to fix: e.g. `mean(subgoal, frac(0.5, 1))` for the second half.",
    ),
    (
        "constant",
        "warning[constant]: the reward cannot vary.

The checker proved that the reward is the same for every trajectory: its range
is a single value, or no input has a non-zero derivative anywhere and no
condition depends on an input (then it is constant up to rounding).

Why it matters: GRPO's advantage is (r - mean) / std over a group. A constant
reward gives every trajectory advantage 0, so the inner run trains nothing and
its compute is wasted.

How to fix: make the reward depend on the outcome, e.g. `success` or `g1`.

Example:
    0.5 * g1 - 0.5 * g1 + 1   // warns",
    ),
    (
        "dead",
        "warning[dead]: an input the formula uses cannot change the reward.

The checker proved that the derivative of the reward with respect to this
primitive (or every reduction of this signal) is 0 everywhere and that no
condition which can go both ways reads it: it is multiplied by 0, cancels out,
sits in a branch that is never taken, or is clamped away.

Why it matters: the formula looks like it rewards something it does not. For the
Meta-Optimizer it is wasted length; for a reader, a misleading term.

How to fix: remove the input, or give it a weight that matters.

Example:
    0.4 * g1 + 0 * g2     // warns about g2
    min(g1, 2) + g2 * 0   // warns about g2",
    ),
    (
        "div-by-zero",
        "error[div-by-zero]: a denominator can be 0.

The checker computed the range of the denominator over all inputs in their
declared ranges, and 0 is inside it. Dividing by 0 gives an infinite or NaN
reward. The primary span is the denominator; the message shows its range.

Why it matters: one NaN reward in a GRPO group poisons the group's mean and
standard deviation, and with them every advantage of that group.

How to fix: keep the denominator away from 0, e.g. `x / (y + 0.01)` or
`x / max(y, 0.01)`, or guard it: inside `if y > 0.1 then x / y else 0` the
division is analysed only where `y > 0.1`. The analysis knows that two
occurrences of one value are equal (`x - x` is 0) and splits an input read
several times, but it can still reject a safe formula whose safety rests on
a relation it does not see (two reductions of one signal over different
windows are independent to it): write each value once where you can.

Example (household, success in [0, 1]):
    1 / success                                  // error
    1 / (success + 0.1)                          // fine
    if success > 0.5 then 1 / success else 0     // fine",
    ),
    (
        "domain-file",
        "error[domain-file]: a domain file was given where a reward file is expected.

A domain file (stdlib/NAME.drl) declares the primitives and signals an
environment produces and its horizon; it has no `reward`. A reward file
`use`s a domain and ends in `reward EXPR;`. Compiling a domain file as a
reward declares every name a second time, which is not the real problem.

How to fix: pass a reward file that uses the domain.

Example:
    derl train --reward stdlib/household.drl ...       // refused
    derl train --reward examples/household/avg.drl ... // fine",
    ),
    (
        "duplicate-horizon",
        "error[duplicate-horizon]: a file declares `horizon` twice.

`horizon N;` is the most steps a trajectory of the domain has. Two of them in
one file leave a reader guessing which one holds (the checker would take the
smaller).

How to fix: keep one `horizon N;`.",
    ),
    (
        "duplicate-name",
        "error[duplicate-name]: a name is declared twice.

Primitives, signals and `let` bindings share one namespace with the domains a
file uses. A second declaration of the same name would make every use
ambiguous.

How to fix: rename one of them.",
    ),
    (
        "duplicate-outcome",
        "error[duplicate-outcome]: two primitives are marked `outcome`.

The outcome primitive is the one that means task success; the `hackable` and
`anti-aligned` lints compare rewards along it. There can be only one.

How to fix: keep `outcome` on the primitive that means success.",
    ),
    (
        "duplicate-reward",
        "error[duplicate-reward]: a file has more than one `reward`.

A reward file defines exactly one reward formula.

How to fix: keep one `reward EXPR;` and turn the others into `let` bindings.",
    ),
    (
        "exp-overflow",
        "error[exp-overflow]: `exp` of this argument can overflow to infinity.

exp(x) is infinite in f64 for x above about 709.78. The checker found that the
argument's range reaches beyond that.

Why it matters: an infinite reward makes GRPO's statistics NaN.

How to fix: bound the argument (`exp(min(x, 20))`), or use a saturating
function such as `sigmoid(x)` or `tanh(x)`.

Example (household, horizon 50):
    exp(sum(subgoal, all) * 20)   // error: up to exp(1000)
    exp(mean(subgoal, all))       // fine",
    ),
    (
        "hackable",
        "warning[hackable]: a failed trajectory can score at least as much as a successful one.

With the outcome primitive at its minimum (failure) the best reward reachable is
at least the worst reward with the outcome at its maximum (success). The checker
first tries to prove the opposite from interval bounds; when it cannot, it
searches for a concrete pair and reports it only after the interpreter confirms
it. The notes give the value of every input in both trajectories.

Why it matters: this is reward hacking in its plainest form. A policy can earn
more by gaming the shaping terms (format, length, proxy signals) than by
solving the task, and GRPO will find that.

How to fix: make the outcome dominate. Give it a weight larger than the total
range of all other terms, or gate the shaping:
    if success > 0.5 then 1 + 0.5 * shaping else 0.5 * shaping
with shaping in [0, 1].

Example (paper_math):
    0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4   // warns: 0.6 when g1 fails
    0.7 * g1 + 0.1 * g2 + 0.1 * g3 + 0.1 * g4   // fine",
    ),
    (
        "limit",
        "error[limit]: the file exceeds a resource limit of the parser.

The compiler accepts formulas from an untrusted generator, so it bounds the
file size, the number of tokens and the nesting depth rather than risk
exhausting memory or the stack.

How to fix: write a smaller formula (factor repeated parts into `let`
bindings), or raise the limit in the compiler's options.",
    ),
    (
        "log-domain",
        "error[log-domain]: `log` of this argument can be undefined.

log(x) is -inf at 0 and NaN below 0. The checker found that the argument's range
reaches 0 or below. The primary span is the argument; the message shows its
range.

How to fix: keep the argument positive, e.g. `log(x + 1e-6)` or
`log(max(x, 1e-6))`.

Example (household):
    log(mean(subgoal, all))          // error: empty windows give 0
    log(mean(subgoal, all) + 0.01)   // fine",
    ),
    (
        "missing-reward",
        "error[missing-reward]: the file defines `let`s but no `reward`.

A reward file is either a bare expression or a list of items ending in one
`reward EXPR;`.

How to fix: add `reward NAME;` for the binding you meant.",
    ),
    (
        "not-a-signal",
        "error[not-a-signal]: a reduction reads something that is not a signal.

`mean`, `sum`, `min`, `max`, `first` and `last` with a window reduce the
per-step values of a signal. A primitive has one value per trajectory and a
`let` binding is a formula; neither has steps.

How to fix: use the primitive directly, or reduce a signal of the domain.",
    ),
    (
        "not-allowed-in-domain",
        "error[not-allowed-in-domain]: a domain file may only declare primitives, signals and a horizon.

Domain files (`use NAME;`) describe what an environment measures. Formulas,
`let`s and `use`s belong in reward files.

How to fix: move the item into a reward file that says `use` this domain.",
    ),
    (
        "not-constant",
        "error[not-constant]: a range bound must be a constant.

Declared ranges are fixed facts about the environment; the checker's proofs
start from them. A bound may be a constant expression such as `1 + 1e-6`, not a
name.

How to fix: write the bound as a number or an arithmetic expression of numbers.",
    ),
    (
        "pow-domain",
        "error[pow-domain]: `pow(x, k)` can be NaN or infinite here.

A fractional power of a negative number is NaN, and a negative power of 0 is
infinite. The checker found the base's range reaching below 0 (fractional k) or
containing 0 (negative k).

How to fix: keep the base in the domain: `pow(max(x, 0), 0.5)`,
`pow(abs(x), 1.5)`, or `pow(x + 0.01, -1)`.",
    ),
    (
        "signal-outside-reduction",
        "error[signal-outside-reduction]: a signal is used as a number.

A signal has one value per step, so it has no single value per trajectory. It
must be reduced over a window first.

How to fix: write e.g. `mean(subgoal, all)`, `last(subgoal, late)` or
`sum(subgoal, early)`.",
    ),
    (
        "sqrt-domain",
        "error[sqrt-domain]: `sqrt` of this argument can be NaN.

sqrt(x) is NaN below 0 (sqrt(-0) is -0, which is fine). The checker found the
argument's range reaching below 0.

How to fix: `sqrt(max(x, 0))` or `sqrt(abs(x))`.

Example (paper_math):
    sqrt(g1 - g2)           // error
    sqrt(max(g1 - g2, 0))   // fine",
    ),
    (
        "syntax",
        "error[syntax]: the text is not a formula of the language.

The parser expected something else at the marked place; the message lists what
it expected. The grammar is grammar/reward.pest; docs/language.md describes it.

How to fix: compare with the expected tokens. Common slips: `**` for `pow(x, k)`,
`&&`/`||` for `and`/`or`, a missing `;` after an item.",
    ),
    (
        "type-mismatch",
        "error[type-mismatch]: a condition where a number is needed, or the reverse.

The language has two types. A condition (a comparison `a < b`, or conditions
joined by `and`, `or`, `not`) is true or false; it appears only after `if` and
under `and`/`or`/`not`. Everything else is a number: rewards, `let`s, operands
of `+ - * /`, function arguments, both sides of a comparison. A parenthesised
expression has the type of what is inside.

Why it matters: a reward is one f64 per trajectory; the language never turns
true/false into 1/0 behind your back, so you choose the values.

How to fix: to score a condition, give each case a number; to branch on a
number, compare it.

Example:
    reward 0.5 * (mean(subgoal, all) > 0.5);               // error
    reward 0.5 * (if mean(subgoal, all) > 0.5 then 1 else 0);
    reward if success then 1 else 0;                       // error
    reward if success > 0.5 then 1 else 0;",
    ),
    (
        "unbounded",
        "error[unbounded]: no finite bound could be proven.

Three causes: a `sum` over a signal in a domain without a `horizon` (a
trajectory can have any number of steps); an operation that can overflow to
infinity; or a reward whose range exceeds the magnitude bound (1e6 by default).

Why it matters: GRPO's advantages are normalized per group; a reward that can
be huge or infinite makes them NaN or lets one trajectory decide a whole group.

How to fix: use `mean` instead of `sum` or declare `horizon N;` in the domain;
scale terms down; bound them with `clamp(x, lo, hi)` or `tanh`.",
    ),
    (
        "unknown-domain",
        "error[unknown-domain]: no domain file with this name.

`use NAME;` (or `--domain NAME`) looks for NAME.drl in each `--stdlib DIR`, then
in the embedded standard library (household, paper_math).

How to fix: check the spelling (the help suggests the nearest name), or pass
`--stdlib DIR` with a directory holding NAME.drl.",
    ),
    (
        "unknown-name",
        "error[unknown-name]: a name is not declared.

Names are the primitives and signals of the used domains and the file's `let`
bindings. The help suggests the nearest declared name.

How to fix: check the spelling, add `use DOMAIN;` (or `--domain`), or declare
the binding before the reward.",
    ),
    (
        "unused-let",
        "warning[unused-let]: a `let` binding does not reach the reward.

Only nodes the reward reaches are compiled; an unused binding is dead text that
the checker never proves anything about.

How to fix: use it in the reward, or delete it.",
    ),
    (
        "veto",
        "warning[veto]: a product of two or more factors that can each be 0.

When any one factor is 0 the whole product is 0, whatever the others are. The
checker reports the product only after finding, for each factor, a concrete
trajectory on which that factor is 0, confirmed by the interpreter; the notes
give those trajectories.

Why it matters: a trajectory that fails one factor gets no credit for progress
on the others, so that progress is invisible to GRPO. The DERL paper found
evolution moving away from such multiplicative \"veto\" chains.

How to fix: use a weighted sum (`0.5 * a + 0.5 * b`), or keep each factor away
from 0 (`(0.1 + 0.9 * a) * (0.1 + 0.9 * b)`).

Example (household):
    success * mean(subgoal, all)                 // warns
    0.7 * success + 0.3 * mean(subgoal, all)     // fine",
    ),
    (
        "wrong-domain",
        "error[wrong-domain]: the reward is written for another environment's domain.

The runtime (`derl train`, `derl run`) compiles a reward against the domain of
the environment it trains in (`--env`, `[env] name`). A file that says
`use OTHER;` reads OTHER's primitives and signals, which this environment does
not produce, or produces with another meaning, even where names coincide.

How to fix: write `use DOMAIN;` for the environment you train in, or train in
the environment the file was written for.

Example (training in `household`):
    use paper_math; reward g1;    // error
    use household; reward success; // fine",
    ),
];

/// The explanation of `code`, when it is a code of the project.
pub fn explain(code: &str) -> Option<&'static str> {
    CODES
        .binary_search_by(|(c, _)| (*c).cmp(code))
        .ok()
        .map(|i| CODES[i].1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_sorted_and_unique() {
        for w in CODES.windows(2) {
            assert!(w[0].0 < w[1].0, "{} before {}", w[0].0, w[1].0);
        }
        assert!(explain("veto").is_some());
        assert!(explain("nope").is_none());
    }
}
