//! The functions JIT code calls: `extern "C"` wrappers around the very
//! expressions the interpreter evaluates, so both engines run the same machine
//! code (the platform libm) wherever Cranelift has no provably identical
//! instruction.

use crate::semantics;

/// `exp(x)`, as the interpreter computes it.
pub extern "C" fn derl_exp(x: f64) -> f64 {
    x.exp()
}

/// `log(x)` (natural), as the interpreter computes it.
pub extern "C" fn derl_log(x: f64) -> f64 {
    x.ln()
}

/// `tanh(x)`, as the interpreter computes it.
pub extern "C" fn derl_tanh(x: f64) -> f64 {
    x.tanh()
}

/// `sigmoid(x)`: [`semantics::sigmoid`].
pub extern "C" fn derl_sigmoid(x: f64) -> f64 {
    semantics::sigmoid(x)
}

/// `pow(x, k)`: [`semantics::pow`].
pub extern "C" fn derl_pow(x: f64, k: f64) -> f64 {
    semantics::pow(x, k)
}

/// One imported function: its symbol and its address.
pub(crate) struct Import {
    pub name: &'static str,
    pub addr: *const u8,
}

/// Every symbol JIT code may import, registered with each `JITBuilder`.
pub(crate) fn imports() -> [Import; 5] {
    [
        Import {
            name: "derl_exp",
            addr: derl_exp as *const u8,
        },
        Import {
            name: "derl_log",
            addr: derl_log as *const u8,
        },
        Import {
            name: "derl_tanh",
            addr: derl_tanh as *const u8,
        },
        Import {
            name: "derl_sigmoid",
            addr: derl_sigmoid as *const u8,
        },
        Import {
            name: "derl_pow",
            addr: derl_pow as *const u8,
        },
    ]
}
