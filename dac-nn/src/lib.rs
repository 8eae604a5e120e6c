//! dac-nn
