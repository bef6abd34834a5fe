//! Which TCP connections the gateway keeps: a pure bookkeeping of connection slots, so that
//! peers without the key cannot starve the planner.
//!
//! * In: a new connection's peer address; a connection's first authenticated frame (tag valid,
//!   sequence number admitted by the replay guard); a connection's end.
//! * Out: the connection's id and the id of a connection to drop for it, or a refusal.
//!
//! Two pools. **Pending** connections have not yet sent an authenticated frame; there are at
//! most `max_pending` of them, and at most `max_pending_per_addr` from one address. A new
//! connection never waits: when its address's share or the pool is full, a pending connection
//! (of that address, or of all) is dropped for it — one that has sent frames that failed to
//! authenticate first (most failures first), else the *oldest* — so a flood of idle, slow or
//! forging connections only ever displaces itself, and an honest planner that sends its frame
//! at once gets through. Pending connections also have a deadline ([`GatewayOptions::auth_timeout`]).
//! **Authenticated** connections hold one of `network.max_clients` slots and are never
//! displaced; when those are all taken, a further authenticated connection is refused with
//! `TooManyClients`.
//!
//! [`GatewayOptions::auth_timeout`]: super::GatewayOptions::auth_timeout

use std::collections::BTreeMap;
use std::net::IpAddr;

/// A connection's id: increasing in the order connections arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ConnId(pub u64);

/// The pools' sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Authenticated connections (`network.max_clients`).
    pub max_authenticated: usize,
    /// Pending connections in all.
    pub max_pending: usize,
    /// Pending connections from one address.
    pub max_pending_per_addr: usize,
}

/// A new connection's place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Admitted {
    /// Its id.
    pub id: ConnId,
    /// A pending connection to drop to make room for it.
    pub evict: Option<ConnId>,
}

/// Why a connection cannot be promoted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PromoteError {
    /// Every authenticated slot is taken.
    Full {
        /// The limit.
        max: usize,
    },
    /// The connection is not known (already closed or dropped).
    Unknown,
}

#[derive(Debug, Clone, Copy)]
struct Conn {
    addr: IpAddr,
    authenticated: bool,
    /// Frames that failed to authenticate.
    failures: u32,
}

/// The bookkeeping.
#[derive(Debug, Clone)]
pub struct Admission {
    limits: Limits,
    next: u64,
    conns: BTreeMap<ConnId, Conn>,
}

impl Admission {
    /// Empty pools (every limit at least 1).
    pub fn new(limits: Limits) -> Self {
        let limits = Limits {
            max_authenticated: limits.max_authenticated.max(1),
            max_pending: limits.max_pending.max(1),
            max_pending_per_addr: limits.max_pending_per_addr.clamp(1, limits.max_pending.max(1)),
        };
        Self { limits, next: 0, conns: BTreeMap::new() }
    }

    /// Takes a new connection from `addr`; see the [module docs](self).
    pub fn admit(&mut self, addr: IpAddr) -> Admitted {
        // The most failures first, then the oldest (ids increase with arrival).
        let oldest_pending = |conns: &BTreeMap<ConnId, Conn>, only: Option<IpAddr>| {
            conns
                .iter()
                .filter(|(_, c)| !c.authenticated && only.is_none_or(|a| a == c.addr))
                .min_by_key(|(id, c)| (std::cmp::Reverse(c.failures), **id))
                .map(|(id, _)| *id)
        };
        let evict = if self.pending_from(addr) >= self.limits.max_pending_per_addr {
            oldest_pending(&self.conns, Some(addr))
        } else if self.pending() >= self.limits.max_pending {
            oldest_pending(&self.conns, None)
        } else {
            None
        };
        if let Some(e) = evict {
            self.conns.remove(&e);
        }
        let id = ConnId(self.next);
        self.next += 1;
        self.conns.insert(id, Conn { addr, authenticated: false, failures: 0 });
        Admitted { id, evict }
    }

    /// Moves a pending connection to an authenticated slot (idempotent for one already there).
    pub fn promote(&mut self, id: ConnId) -> Result<(), PromoteError> {
        let authenticated = self.authenticated();
        let c = self.conns.get_mut(&id).ok_or(PromoteError::Unknown)?;
        if c.authenticated {
            return Ok(());
        }
        if authenticated >= self.limits.max_authenticated {
            return Err(PromoteError::Full { max: self.limits.max_authenticated });
        }
        c.authenticated = true;
        Ok(())
    }

    /// Counts a frame of a pending connection that failed to authenticate; the count so far.
    pub fn note_failure(&mut self, id: ConnId) -> u32 {
        match self.conns.get_mut(&id) {
            Some(c) if !c.authenticated => {
                c.failures = c.failures.saturating_add(1);
                c.failures
            }
            _ => 0,
        }
    }

    /// Forgets a connection (closed, timed out or dropped).
    pub fn close(&mut self, id: ConnId) {
        self.conns.remove(&id);
    }

    /// Whether `id` is still held (it may have been dropped for a newer connection).
    pub fn contains(&self, id: ConnId) -> bool {
        self.conns.contains_key(&id)
    }

    /// Whether `id` is authenticated.
    pub fn is_authenticated(&self, id: ConnId) -> bool {
        self.conns.get(&id).is_some_and(|c| c.authenticated)
    }

    /// Pending connections.
    pub fn pending(&self) -> usize {
        self.conns.values().filter(|c| !c.authenticated).count()
    }

    /// Authenticated connections.
    pub fn authenticated(&self) -> usize {
        self.conns.values().filter(|c| c.authenticated).count()
    }

    fn pending_from(&self, addr: IpAddr) -> usize {
        self.conns.values().filter(|c| !c.authenticated && c.addr == addr).count()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use proptest::prelude::*;

    const A: IpAddr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, 1));
    const B: IpAddr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, 2));

    fn limits() -> Limits {
        Limits { max_authenticated: 2, max_pending: 4, max_pending_per_addr: 3 }
    }

    #[test]
    fn a_new_connection_displaces_the_oldest_pending_one_never_an_authenticated_one() {
        let mut a = Admission::new(limits());
        let planner = a.admit(B).id;
        a.promote(planner).unwrap();
        let first = a.admit(A).id;
        a.admit(A);
        a.admit(A);
        // A's share is full: A's oldest goes.
        assert_eq!(a.admit(A).evict, Some(first));
        // The pool is full (3 of A, 0 of B pending + ...): B's new connection displaces A's oldest.
        let b2 = a.admit(B);
        assert_eq!((a.pending(), a.authenticated()), (4, 1));
        assert!(b2.evict.is_none());
        let b3 = a.admit(B);
        assert!(b3.evict.is_some() && a.contains(planner) && a.is_authenticated(planner));
    }

    #[test]
    fn connections_that_failed_to_authenticate_go_first() {
        let mut a = Admission::new(limits());
        let idle = a.admit(A).id;
        let forger = a.admit(A).id;
        let planner = a.admit(A).id;
        assert_eq!(a.note_failure(forger), 1);
        assert_eq!(a.admit(A).evict, Some(forger));
        assert_eq!(a.admit(A).evict, Some(idle));
        assert!(a.contains(planner));
    }

    #[test]
    fn authenticated_slots_are_bounded() {
        let mut a = Admission::new(limits());
        let ids: Vec<_> = (0..3).map(|_| a.admit(A).id).collect();
        a.promote(ids[0]).unwrap();
        a.promote(ids[1]).unwrap();
        assert_eq!(a.promote(ids[2]), Err(PromoteError::Full { max: 2 }));
        a.close(ids[0]);
        assert_eq!(a.promote(ids[2]), Ok(()));
        assert_eq!(a.promote(ConnId(99)), Err(PromoteError::Unknown));
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(0x4144_4d49), ..ProptestConfig::default() })]

        /// Under any sequence of arrivals, promotions and closes: the pools never exceed their
        /// limits, an authenticated connection is never evicted, and a new connection is always
        /// admitted (so the planner always gets a chance to authenticate).
        #[test]
        fn pools_stay_bounded_and_the_planner_always_gets_in(ops in proptest::collection::vec((0u8..3, 0u8..3, any::<u8>()), 1..300)) {
            let lim = Limits { max_authenticated: 3, max_pending: 8, max_pending_per_addr: 5 };
            let mut a = Admission::new(lim);
            let mut live: Vec<ConnId> = Vec::new();
            for (op, addr, pick) in ops {
                let addr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, addr));
                match op {
                    0 => {
                        let before: Vec<ConnId> = live.iter().copied().filter(|id| a.is_authenticated(*id)).collect();
                        let ad = a.admit(addr);
                        if let Some(e) = ad.evict {
                            prop_assert!(!before.contains(&e));
                            live.retain(|x| *x != e);
                        }
                        prop_assert!(a.contains(ad.id));
                        live.push(ad.id);
                    }
                    1 if !live.is_empty() => {
                        let id = live[usize::from(pick) % live.len()];
                        let _ = a.promote(id);
                    }
                    _ if !live.is_empty() => {
                        let id = live.remove(usize::from(pick) % live.len());
                        a.close(id);
                    }
                    _ => {}
                }
                prop_assert!(a.pending() <= lim.max_pending);
                prop_assert!(a.authenticated() <= lim.max_authenticated);
                for id in &live {
                    prop_assert!(a.contains(*id));
                }
            }
        }
    }
}
