//! The token automaton derived from `grammar/reward.pest`: masks for
//! constrained decoding. (Being written: see issue D.)
