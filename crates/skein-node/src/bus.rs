//! # Transports: how nodes exchange payloads
//!
//! A node sees its transport as an [`Endpoint`]: it publishes a payload on
//! a key expression and receives the payloads others published. Two
//! transports implement it: [`MemoryBus`] (threads of one process, for
//! tests and the in-process twin) and [`crate::zenoh_bus`] (Eclipse Zenoh
//! between processes and machines). Both carry the encoded bytes of
//! [`crate::wire`], so the in-memory twin exercises the same encoder and
//! decoder as the network.

use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::Duration;

/// A transport failure (the peer set is gone, the session closed).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("transport: {0}")]
pub struct TransportError(pub String);

/// One node's access to the transport.
pub trait Endpoint: Send {
    /// Publishes `payload` on `key` to every other node.
    fn publish(&mut self, key: &str, payload: Vec<u8>) -> Result<(), TransportError>;

    /// The next payload another node published, with its key; `None` when
    /// none came within `timeout`.
    fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError>;

    /// The names of the nodes whose liveliness token vanished since the
    /// last call (a process ended, a host was cut off), oldest first; a
    /// transport without liveliness has none.
    fn departures(&mut self) -> Vec<String> {
        Vec::new()
    }
}

impl Endpoint for Box<dyn Endpoint> {
    fn publish(&mut self, key: &str, payload: Vec<u8>) -> Result<(), TransportError> {
        (**self).publish(key, payload)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError> {
        (**self).recv(timeout)
    }

    fn departures(&mut self) -> Vec<String> {
        (**self).departures()
    }
}

/// Payloads between threads: every endpoint's publications go to every
/// other endpoint, in order (a full mesh with ideal links).
pub struct MemoryBus;

impl MemoryBus {
    /// `count` connected endpoints.
    pub fn endpoints(count: usize) -> Vec<MemoryEndpoint> {
        let (senders, receivers): (Vec<_>, Vec<_>) = (0..count).map(|_| channel()).unzip();
        receivers
            .into_iter()
            .enumerate()
            .map(|(me, inbox)| MemoryEndpoint {
                peers: senders.iter().enumerate().filter(|(k, _)| *k != me).map(|(_, s)| s.clone()).collect(),
                inbox,
            })
            .collect()
    }
}

/// One endpoint of a [`MemoryBus`].
pub struct MemoryEndpoint {
    peers: Vec<Sender<(String, Vec<u8>)>>,
    inbox: Receiver<(String, Vec<u8>)>,
}

impl Endpoint for MemoryEndpoint {
    fn publish(&mut self, key: &str, payload: Vec<u8>) -> Result<(), TransportError> {
        // A peer that has ended (its receiver dropped) no longer listens;
        // the others still get the payload, as on a network.
        for p in &self.peers {
            let _ = p.send((key.to_string(), payload.clone()));
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError> {
        match self.inbox.recv_timeout(timeout) {
            Ok(m) => Ok(Some(m)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(TransportError("every peer has ended".into())),
        }
    }
}

/// An endpoint that first hands back payloads already taken from it
/// (those that came during start-up and belong to the run).
pub struct Replay {
    stash: std::collections::VecDeque<(String, Vec<u8>)>,
    inner: Box<dyn Endpoint>,
}

impl Replay {
    /// `inner`, whose next payloads are `stash`, in order.
    pub fn new(inner: Box<dyn Endpoint>, stash: Vec<(String, Vec<u8>)>) -> Self {
        Self { stash: stash.into(), inner }
    }
}

impl Endpoint for Replay {
    fn publish(&mut self, key: &str, payload: Vec<u8>) -> Result<(), TransportError> {
        self.inner.publish(key, payload)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError> {
        match self.stash.pop_front() {
            Some(m) => Ok(Some(m)),
            None => self.inner.recv(timeout),
        }
    }

    fn departures(&mut self) -> Vec<String> {
        self.inner.departures()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_other_endpoint_hears_each_publication_once() {
        let mut e = MemoryBus::endpoints(3);
        e[0].publish("k", vec![1]).unwrap();
        e[2].publish("k", vec![2]).unwrap();
        let t = Duration::from_millis(10);
        assert_eq!(e[1].recv(t).unwrap(), Some(("k".into(), vec![1])));
        assert_eq!(e[1].recv(t).unwrap(), Some(("k".into(), vec![2])));
        assert_eq!(e[1].recv(t).unwrap(), None);
        assert_eq!(e[0].recv(t).unwrap(), Some(("k".into(), vec![2])));
        assert_eq!(e[0].recv(t).unwrap(), None);
        assert_eq!(e[2].recv(t).unwrap(), Some(("k".into(), vec![1])));
        assert_eq!(e[2].recv(t).unwrap(), None);
    }

    #[test]
    fn replay_hands_back_the_stash_first() {
        let mut e = MemoryBus::endpoints(2);
        let b = e.pop().unwrap();
        e[0].publish("k", vec![2]).unwrap();
        let mut r = Replay::new(Box::new(b), vec![("s".into(), vec![1])]);
        let t = Duration::from_millis(10);
        assert_eq!(r.recv(t).unwrap(), Some(("s".into(), vec![1])));
        assert_eq!(r.recv(t).unwrap(), Some(("k".into(), vec![2])));
        assert_eq!(r.recv(t).unwrap(), None);
    }
}
