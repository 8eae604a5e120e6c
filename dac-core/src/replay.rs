//! The replay buffer: a preallocated ring of fixed capacity with uniform
//! sampling (with replacement) into caller-owned batch buffers.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::state::{StateError, Tensor, TensorData, TensorMap, get_f32};

/// One sampled minibatch, row-major, reused across updates.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// Rows.
    pub size: usize,
    /// `[size, obs_dim]`.
    pub obs: Vec<f32>,
    /// `[size, action_dim]`, in `[-1, 1]`.
    pub action: Vec<f32>,
    /// `[size]`.
    pub reward: Vec<f32>,
    /// `[size]`: 0 where the next state is terminal, 1 otherwise.
    pub mask: Vec<f32>,
    /// `[size, obs_dim]`.
    pub next_obs: Vec<f32>,
}

impl Batch {
    /// A batch of `size` rows for the given dimensions.
    pub fn new(size: usize, obs_dim: usize, action_dim: usize) -> Self {
        Self {
            size,
            obs: vec![0.0; size * obs_dim],
            action: vec![0.0; size * action_dim],
            reward: vec![0.0; size],
            mask: vec![0.0; size],
            next_obs: vec![0.0; size * obs_dim],
        }
    }
}

/// A ring buffer of transitions `(s, a, r, mask, s')`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    action_dim: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    mask: Vec<f32>,
    next_obs: Vec<f32>,
}

impl ReplayBuffer {
    /// Allocates the whole ring up front, zeroed (`vec![0.0; n]` asks the
    /// allocator for zeroed memory: the OS maps pages in as rows are
    /// written, so a large capacity costs address space, not resident
    /// memory, until it fills).
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize) -> Self {
        assert!(capacity > 0, "replay capacity must be positive");
        Self {
            capacity,
            obs_dim,
            action_dim,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            action: vec![0.0; capacity * action_dim],
            reward: vec![0.0; capacity],
            mask: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
        }
    }

    /// Transitions stored (at most the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The row the next transition goes to.
    pub fn next_row(&self) -> usize {
        self.next
    }

    /// Maximum number of transitions kept.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores one transition, overwriting the oldest when full. The mask is
    /// derived from `terminated` only: a time-limit truncation still
    /// bootstraps.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        terminated: bool,
        next_obs: &[f32],
    ) {
        let (o, a, i) = (self.obs_dim, self.action_dim, self.next);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.action[i * a..(i + 1) * a].copy_from_slice(action);
        self.reward[i] = reward;
        self.mask[i] = if terminated { 0.0 } else { 1.0 };
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Adds the stored rows as `replay.{obs,action,reward,mask,next_obs}`
    /// tensors (only the filled part); returns `(len, next)` for the metadata.
    pub fn export(&self, tensors: &mut TensorMap) -> (usize, usize) {
        let n = self.len;
        let (o, a) = (self.obs_dim, self.action_dim);
        let mut put = |name: &str, data: &[f32], width: usize| {
            tensors.insert(
                format!("replay.{name}"),
                Tensor {
                    shape: vec![n, width],
                    data: TensorData::F32(data[..n * width].to_vec()),
                },
            );
        };
        put("obs", &self.obs, o);
        put("action", &self.action, a);
        put("reward", &self.reward, 1);
        put("mask", &self.mask, 1);
        put("next_obs", &self.next_obs, o);
        (self.len, self.next)
    }

    /// The stored rows of each column as [`Self::export`] names them, with
    /// their widths, borrowed (a checkpoint streams them without a copy).
    pub fn columns(&self) -> [(&'static str, &[f32], usize); 5] {
        let n = self.len;
        let (o, a) = (self.obs_dim, self.action_dim);
        [
            ("replay.obs", &self.obs[..n * o], o),
            ("replay.action", &self.action[..n * a], a),
            ("replay.reward", &self.reward[..n], 1),
            ("replay.mask", &self.mask[..n], 1),
            ("replay.next_obs", &self.next_obs[..n * o], o),
        ]
    }

    /// Restores what [`Self::export`] wrote into this (same-capacity) buffer.
    pub fn import(
        &mut self,
        tensors: &TensorMap,
        len: usize,
        next: usize,
    ) -> Result<(), StateError> {
        if len > self.capacity
            || next >= self.capacity.max(1)
            || (len < self.capacity && next != len)
        {
            return Err(StateError::Meta(format!(
                "replay buffer len {len} / next {next} do not fit capacity {}",
                self.capacity
            )));
        }
        let (o, a) = (self.obs_dim, self.action_dim);
        self.obs[..len * o].copy_from_slice(get_f32(tensors, "replay.obs", &[len, o])?);
        self.action[..len * a].copy_from_slice(get_f32(tensors, "replay.action", &[len, a])?);
        self.reward[..len].copy_from_slice(get_f32(tensors, "replay.reward", &[len, 1])?);
        self.mask[..len].copy_from_slice(get_f32(tensors, "replay.mask", &[len, 1])?);
        self.next_obs[..len * o].copy_from_slice(get_f32(tensors, "replay.next_obs", &[len, o])?);
        (self.len, self.next) = (len, next);
        Ok(())
    }

    /// Fills `batch` with `batch.size` transitions drawn uniformly with
    /// replacement. Allocates nothing.
    pub fn sample<R: rand::Rng + ?Sized>(&self, rng: &mut R, batch: &mut Batch) {
        assert!(
            !self.is_empty(),
            "cannot sample from an empty replay buffer"
        );
        let (o, a) = (self.obs_dim, self.action_dim);
        for row in 0..batch.size {
            let i = rng.random_range(0..self.len);
            batch.obs[row * o..(row + 1) * o].copy_from_slice(&self.obs[i * o..(i + 1) * o]);
            batch.action[row * a..(row + 1) * a].copy_from_slice(&self.action[i * a..(i + 1) * a]);
            batch.reward[row] = self.reward[i];
            batch.mask[row] = self.mask[i];
            batch.next_obs[row * o..(row + 1) * o]
                .copy_from_slice(&self.next_obs[i * o..(i + 1) * o]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn ring_overwrites_oldest_and_masks_only_terminals() {
        let mut buf = ReplayBuffer::new(3, 1, 1);
        for k in 0..5 {
            let x = k as f32;
            buf.push(&[x], &[x], x, k == 4, &[x + 0.5]);
        }
        assert_eq!(buf.len(), 3);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let mut batch = Batch::new(64, 1, 1);
        buf.sample(&mut rng, &mut batch);
        let mut seen = [false; 5];
        for r in 0..64 {
            let k = batch.obs[r] as usize;
            assert!(k >= 2, "transition {k} should have been overwritten");
            seen[k] = true;
            assert_eq!(batch.next_obs[r], batch.obs[r] + 0.5);
            assert_eq!(batch.reward[r], batch.obs[r]);
            assert_eq!(batch.mask[r], if k == 4 { 0.0 } else { 1.0 });
        }
        assert!(
            seen[2] && seen[3] && seen[4],
            "uniform sampling reaches every stored row"
        );
    }

    #[test]
    fn same_seed_same_batch() {
        let mut buf = ReplayBuffer::new(100, 2, 1);
        for k in 0..100 {
            buf.push(&[k as f32, 0.0], &[0.0], 0.0, false, &[0.0, 0.0]);
        }
        let sample = |seed| {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut b = Batch::new(16, 2, 1);
            buf.sample(&mut rng, &mut b);
            b.obs
        };
        assert_eq!(sample(7), sample(7));
        assert_ne!(sample(7), sample(8));
    }
}
