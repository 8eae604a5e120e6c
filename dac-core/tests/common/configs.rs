//! Small agent configurations several tests build.

use dac_core::BroConfig;
use dac_core::config::{BroNetShape, CommonConfig};

/// BRO at test sizes: BroNets of `width` and `blocks` for the critic, pi_c
/// and pi_o, `batch` rows, `quantiles` quantiles, the rest BRO's defaults.
pub fn small_bro(width: usize, blocks: usize, batch: usize, quantiles: usize) -> BroConfig {
    let shape = BroNetShape { width, blocks };
    let d = BroConfig::default();
    BroConfig {
        common: CommonConfig {
            critic_bronet: Some(shape),
            actor_bronet: Some(shape),
            batch_size: batch,
            ..d.common
        },
        quantiles,
        optimistic_bronet: shape,
        ..d
    }
}
