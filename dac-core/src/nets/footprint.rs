//! [`Footprint`]: the networks an agent trains, sized for the memory check
//! before anything is allocated, from the same [`MlpSpec`]s the agent
//! builds ([`Actor::spec_for`](super::Actor::spec_for),
//! [`Critic::spec_for`](super::Critic::spec_for)).

use crate::backend::MlpSpec;
use crate::config::CommonConfig;

use super::actor::actor_spec;
use super::critic::critic_spec;

/// One trained network (an actor, a critic ensemble) as the memory check
/// sizes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NetworkFootprint {
    /// Trained parameters (each with its gradient and two Adam moments).
    pub parameters: u128,
    /// Whether the network keeps a target copy of its parameters.
    pub target: bool,
    /// Hidden units per batch row (every member's), each one activation.
    pub hidden_units: u128,
}

impl NetworkFootprint {
    /// The network of `spec`, with or without a target copy.
    pub fn of(spec: &MlpSpec, target: bool) -> Self {
        Self {
            parameters: spec.parameter_count(),
            target,
            hidden_units: spec.hidden_units(),
        }
    }
}

/// The networks an agent trains ([`crate::AlgoConfig::footprint`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Footprint {
    /// Every trained network.
    pub networks: Vec<NetworkFootprint>,
}

impl Footprint {
    /// What every agent of `config` trains at least: one Tanh-Normal actor
    /// (no target) and the critic ensemble of `critic_outputs` outputs per
    /// member, with its target copy.
    pub fn actor_and_critic(
        config: &CommonConfig,
        obs_dim: usize,
        action_dim: usize,
        critic_outputs: usize,
    ) -> Self {
        Self {
            networks: vec![
                Self::actor(config, obs_dim, action_dim),
                NetworkFootprint::of(
                    &critic_spec(config, obs_dim, action_dim, critic_outputs),
                    true,
                ),
            ],
        }
    }

    /// One Tanh-Normal actor of `config`, without a target copy (the
    /// optimistic actors of DAC and BRO are sized as this one).
    pub fn actor(config: &CommonConfig, obs_dim: usize, action_dim: usize) -> NetworkFootprint {
        NetworkFootprint::of(&actor_spec(config, obs_dim, action_dim), false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::BroNetShape;

    /// The memory check's closed forms before the footprint counted from
    /// the specs: an MLP's weights, biases and LayerNorm gains and biases;
    /// a BroNet's input layer, residual blocks and head.
    fn mlp(input: usize, hidden: &[usize], output: usize, layer_norm: bool) -> u128 {
        let mut w = vec![input as u128];
        w.extend(hidden.iter().map(|&h| h as u128));
        w.push(output as u128);
        let dense: u128 = w.windows(2).map(|p| p[0] * p[1] + p[1]).sum();
        let norm: u128 = hidden.iter().map(|&h| 2 * h as u128).sum();
        dense + if layer_norm { norm } else { 0 }
    }

    fn bronet(input: usize, shape: BroNetShape, output: usize) -> u128 {
        let (w, b) = (shape.width as u128, shape.blocks as u128);
        let layer = |fan_in: u128| fan_in * w + 3 * w;
        layer(input as u128) + 2 * b * layer(w) + w * output as u128 + output as u128
    }

    #[test]
    fn the_specs_count_what_the_closed_forms_do() {
        let (o, a) = (17, 6);
        let mlp_config = CommonConfig {
            actor_hidden: vec![64, 32],
            critic_hidden: vec![48, 48, 24],
            num_critics: 3,
            ..CommonConfig::default()
        };
        let f = Footprint::actor_and_critic(&mlp_config, o, a, 5);
        assert_eq!(f.networks[0].parameters, mlp(o, &[64, 32], 2 * a, false));
        assert_eq!(f.networks[0].hidden_units, 96);
        assert!(!f.networks[0].target);
        assert_eq!(
            f.networks[1].parameters,
            3 * mlp(o + a, &[48, 48, 24], 5, true)
        );
        assert_eq!(f.networks[1].hidden_units, 3 * 120);
        assert!(f.networks[1].target);
        let shape = BroNetShape {
            width: 40,
            blocks: 2,
        };
        let bro_config = CommonConfig {
            actor_bronet: Some(BroNetShape::ACTOR),
            critic_bronet: Some(shape),
            ..CommonConfig::default()
        };
        let f = Footprint::actor_and_critic(&bro_config, o, a, 100);
        assert_eq!(
            f.networks[0].parameters,
            bronet(o, BroNetShape::ACTOR, 2 * a)
        );
        assert_eq!(f.networks[0].hidden_units, 3 * 256);
        assert_eq!(f.networks[1].parameters, 2 * bronet(o + a, shape, 100));
        assert_eq!(f.networks[1].hidden_units, 2 * 5 * 40);
    }
}
