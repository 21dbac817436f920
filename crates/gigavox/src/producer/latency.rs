//! A producer that takes its time: every brick arrives `latency` later, as from a slow disk or network.
//! For demonstrations of streaming (`--producer-latency`) and for tests that frames never wait for
//! production.

use std::sync::Arc;
use std::time::Duration;

use super::{ContentKey, NodeClass, ProduceError, Producer};
use crate::brick::{Normal, Voxel};
use crate::tree::NodeKey;
use crate::volume::VolumeInfo;

/// Wraps a producer and sleeps `latency` before each brick; everything else, including what it
/// produces, is the inner producer's.
#[derive(Debug)]
pub struct Delayed {
    inner: Arc<dyn Producer>,
    latency: Duration,
}

impl Delayed {
    pub fn new(inner: Arc<dyn Producer>, latency: Duration) -> Self {
        Self { inner, latency }
    }
}

impl Producer for Delayed {
    fn info(&self) -> &VolumeInfo {
        self.inner.info()
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        self.inner.classify(key)
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        std::thread::sleep(self.latency);
        self.inner.produce_brick(key, brick)
    }

    fn produce_normals(
        &self,
        key: NodeKey,
        brick: &[Voxel],
        normals: &mut Vec<Normal>,
    ) -> Result<(), ProduceError> {
        self.inner.produce_normals(key, brick, normals)
    }

    fn brick_content(&self, key: NodeKey) -> Option<ContentKey> {
        self.inner.brick_content(key)
    }

    fn subtree_content(&self, key: NodeKey) -> Option<ContentKey> {
        self.inner.subtree_content(key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::producer::menger::MengerSponge;

    #[test]
    fn a_delayed_producer_gives_the_inner_bricks_each_after_its_latency() {
        let inner: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 3).expect("valid sponge"));
        let delayed = Delayed::new(inner.clone(), Duration::from_millis(20));
        let key = NodeKey::ROOT;
        let len = crate::brick::BrickLayout::new(inner.info().tree.brick_size).voxels();
        let (mut a, mut b) = (vec![0; len], vec![0; len]);
        let start = std::time::Instant::now();
        delayed.produce_brick(key, &mut a).expect("root brick");
        assert!(start.elapsed() >= Duration::from_millis(20));
        inner.produce_brick(key, &mut b).expect("root brick");
        assert_eq!(a, b, "the inner producer's voxels");
        let (mut na, mut nb) = (Vec::new(), Vec::new());
        delayed.produce_normals(key, &a, &mut na).expect("normals");
        inner.produce_normals(key, &b, &mut nb).expect("normals");
        assert_eq!(na, nb, "the inner producer's normals");
        assert_eq!(delayed.classify(key).ok(), inner.classify(key).ok());
        assert_eq!(delayed.subtree_content(key), inner.subtree_content(key));
    }
}
