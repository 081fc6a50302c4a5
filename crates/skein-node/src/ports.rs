//! # Ports: where a launch's nodes listen on loopback
//!
//! [`free_ports`] picks a block of consecutive ports that are free for TCP
//! and UDP, **outside the kernel's ephemeral range**. The kernel gives every
//! outgoing connection its source port from that range, so a port picked
//! there (the kernel's own pick of port 0) and released until its node
//! listens can be taken in between by another node's connection: a launch
//! of hierarchy-12 once failed that way (`Can not create a new TCP listener
//! bound to tcp/127.0.0.1:36763: Address already in use`, a port inside
//! Linux's default range 32768–60999). Ports outside the range are handed
//! out only to listeners that ask for them by number.
//!
//! A port is free when this process can bind it; it stays free until a
//! node binds it only if nothing else on the host asks for that number in
//! between. The block starts at a random place, so that launches running
//! at the same time rarely try the same ports.

use std::collections::hash_map::RandomState;
use std::hash::BuildHasher;
use std::net::{Ipv4Addr, TcpListener, UdpSocket};
use std::ops::RangeInclusive;

use anyhow::{Result, bail};

/// The lowest port [`free_ports`] picks: below it are the registered ports
/// of common services and the fixed ports of skein's own tests (174xx).
pub const LOWEST: u16 = 20_000;

/// Linux's default ephemeral range, where the kernel's cannot be read.
const DEFAULT_EPHEMERAL: RangeInclusive<u16> = 32_768..=60_999;

/// The kernel's ephemeral port range
/// (`/proc/sys/net/ipv4/ip_local_port_range`).
pub fn ephemeral_range() -> RangeInclusive<u16> {
    let read = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range").ok();
    let parsed = read.and_then(|s| {
        let mut words = s.split_whitespace().map(|w| w.parse::<u16>().ok());
        Some(words.next()??..=words.next()??)
    });
    parsed.filter(|r| !r.is_empty()).unwrap_or(DEFAULT_EPHEMERAL)
}

/// The first of `count` consecutive loopback ports, each free for TCP and
/// for UDP, from [`LOWEST`] up and outside the ephemeral range (module
/// docs); inside it only where no block outside is free. Every port of the
/// block is held until the whole block is found, then released.
pub fn free_ports(count: usize) -> Result<u16> {
    let most = (u16::MAX - LOWEST) as usize + 1;
    if count == 0 || count > most {
        bail!("{count} ports asked for on 127.0.0.1: from {LOWEST} up there are 1 to {most}");
    }
    let count = count as u16;
    let ephemeral = ephemeral_range();
    let last_start = u16::MAX - (count - 1);
    let outside = |p: &u16| {
        let block = *p..=*p + (count - 1);
        block.end() < ephemeral.start() || block.start() > ephemeral.end()
    };
    let starts: Vec<u16> = (LOWEST..=last_start).filter(outside).collect();
    let inside: Vec<u16> = (LOWEST..=last_start).filter(|p| !outside(p)).collect();
    let offset =
        if starts.is_empty() { 0 } else { (RandomState::new().hash_one(std::process::id()) as usize) % starts.len() };
    let rotated = starts[offset..].iter().chain(&starts[..offset]);
    match first_free_block(rotated.chain(&inside).copied(), count) {
        Some(first) => Ok(first),
        None => bail!(
            "no {count} consecutive free ports on 127.0.0.1 from {LOWEST} up: give the nodes' ports (--base-port)"
        ),
    }
}

/// The first of `starts` whose block of `count` ports is free.
fn first_free_block(starts: impl IntoIterator<Item = u16>, count: u16) -> Option<u16> {
    starts.into_iter().find(|&first| block_is_free(first, count))
}

/// Whether ports `first..first + count` can all be bound, TCP and UDP.
fn block_is_free(first: u16, count: u16) -> bool {
    let mut held = Vec::with_capacity(count as usize);
    for port in first..=first + (count - 1) {
        match (TcpListener::bind((Ipv4Addr::LOCALHOST, port)), UdpSocket::bind((Ipv4Addr::LOCALHOST, port))) {
            (Ok(tcp), Ok(udp)) => held.push((tcp, udp)),
            _ => return false,
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_is_free_outside_the_ephemeral_range() {
        let ephemeral = ephemeral_range();
        let first = free_ports(14).unwrap();
        let last = first + 13;
        assert!(first >= LOWEST, "{first}");
        assert!(last < *ephemeral.start() || first > *ephemeral.end(), "{first}..={last} in {ephemeral:?}");
        // Each is free: a listener binds it.
        for p in first..=last {
            TcpListener::bind((Ipv4Addr::LOCALHOST, p)).unwrap();
        }
    }

    #[test]
    fn a_block_with_a_port_in_use_for_tcp_or_udp_is_passed_over() {
        // A free block of 8: its first port held for TCP, its fifth for UDP.
        let f = free_ports(8).unwrap();
        let _tcp = TcpListener::bind((Ipv4Addr::LOCALHOST, f)).unwrap();
        let _udp = UdpSocket::bind((Ipv4Addr::LOCALHOST, f + 4)).unwrap();
        // Blocks of 2 tried from f on: f (TCP held), f + 3 (UDP held at
        // f + 4), then f + 5, free.
        assert_eq!(first_free_block([f, f + 3, f + 5], 2), Some(f + 5));
        assert_eq!(first_free_block([f, f + 4], 1), None);
        assert_eq!(first_free_block([f + 1], 3), Some(f + 1));
    }

    #[test]
    fn no_port_and_more_ports_than_there_are_are_refused() {
        assert!(free_ports(0).unwrap_err().to_string().contains("0 ports"));
        assert!(free_ports(70_000).unwrap_err().to_string().contains("70000 ports"));
    }
}
