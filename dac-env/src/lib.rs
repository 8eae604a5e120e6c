//! dac-env
