//! The Cranelift JIT: checked programs become native batched scorers.
//! (Being written: see issue C.)
