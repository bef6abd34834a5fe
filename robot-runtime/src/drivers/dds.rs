//! DDS transport for the Go2 (feature `go2`): a RustDDS participant on one network interface
//! and domain, with the sport service's topics typed by [`crate::codec::go2`].
//!
//! RustDDS is a pure-Rust RTPS stack (no C library, no code generator); Cyclone DDS on the
//! robot is another RTPS implementation, so they meet on the wire. The samples are encoded by
//! our own XCDR1 codec through [`Xcdr`] (RustDDS's adapters), not by serde, so the bytes are
//! exactly those pinned by the codec's golden vectors.
//!
//! QoS: writers are reliable (a reliable writer matches best-effort and reliable readers),
//! readers best effort (they match any writer), volatile, keep-last. This is what matches the
//! SDK's endpoints, which use Cyclone's defaults (reliable writers, best-effort readers).
//!
//! The interface: the participant multicasts and advertises only the addresses of the robot
//! file's `driver.interface` (RustDDS `with_only_networks`); `lo` also enables RustDDS's
//! same-host unicast discovery, which is what the simulator and the tests use.

use std::marker::PhantomData;
use std::net::IpAddr;

use rustdds::no_key::{DataReader, DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DataWriterStatus, DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder, RepresentationIdentifier, StatusEvented, TopicKind,
};

use super::go2::{Service, SportLink};
use super::link::LinkError;
use crate::codec::go2::{
    DecodeError, REQUEST_TYPE, RESPONSE_TYPE, Request, Response, SPORT_MODE_STATE_TYPE, SportModeState, TOPIC_MOTION_SWITCHER_REQUEST,
    TOPIC_MOTION_SWITCHER_RESPONSE, TOPIC_SPORT_MODE_STATE, TOPIC_SPORT_REQUEST, TOPIC_SPORT_RESPONSE,
};

/// A codec type that RustDDS can carry.
pub trait XcdrType: Sized + 'static {
    /// The serialized body (after the encapsulation header).
    fn body(&self) -> Vec<u8>;
    /// Decodes a body.
    fn from_body(b: &[u8]) -> Result<Self, DecodeError>;
}

impl XcdrType for Request {
    fn body(&self) -> Vec<u8> {
        self.encode().split_off(4)
    }
    fn from_body(b: &[u8]) -> Result<Self, DecodeError> {
        Request::decode_body(b)
    }
}

impl XcdrType for Response {
    fn body(&self) -> Vec<u8> {
        self.encode().split_off(4)
    }
    fn from_body(b: &[u8]) -> Result<Self, DecodeError> {
        Response::decode_body(b)
    }
}

impl XcdrType for SportModeState {
    fn body(&self) -> Vec<u8> {
        self.encode().split_off(4)
    }
    fn from_body(b: &[u8]) -> Result<Self, DecodeError> {
        SportModeState::decode_body(b)
    }
}

/// RustDDS (de)serializer adapter over the codec: CDR_LE out; CDR_LE in (and XCDR2's plain
/// little-endian encoding, whose bytes are the same for these `@final` types of primitives,
/// strings and octet sequences: no `int64` sits at an offset where 4- and 8-byte alignment
/// differ).
pub struct Xcdr<T>(PhantomData<T>);

/// The decoder object RustDDS asks for.
#[derive(Debug, Clone, Copy, Default)]
pub struct XcdrDecoder;

const ENCODINGS: [RepresentationIdentifier; 2] = [RepresentationIdentifier::CDR_LE, RepresentationIdentifier::CDR2_LE];

impl<T: XcdrType> SerializerAdapter<T> for Xcdr<T> {
    type Error = std::convert::Infallible;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &T) -> Result<rustdds::bytes::Bytes, Self::Error> {
        Ok(rustdds::bytes::Bytes::from(value.body()))
    }
}

impl<'de, T: XcdrType> Decode<'de, T> for XcdrDecoder {
    type Error = DecodeError;
    fn decode_bytes(self, input_bytes: &'de [u8], _encoding: RepresentationIdentifier) -> Result<T, Self::Error> {
        T::from_body(input_bytes)
    }
}

impl<T: XcdrType> DeserializerAdapter<T> for Xcdr<T> {
    type Error = DecodeError;
    type Decoded = T;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }
    fn transform_decoded(decoded: T) -> T {
        decoded
    }
}

impl<T: XcdrType> DefaultDecoder<T> for Xcdr<T> {
    type Decoder = XcdrDecoder;
    const DECODER: XcdrDecoder = XcdrDecoder;
}

/// A reader of `T`.
pub type Reader<T> = DataReader<T, Xcdr<T>>;
/// A writer of `T`.
pub type Writer<T> = DataWriter<T, Xcdr<T>>;

/// The IP addresses of a network interface.
pub fn interface_addrs(interface: &str) -> Result<Vec<IpAddr>, LinkError> {
    let link = format!("dds on {interface}");
    let found = netdev::get_interfaces().into_iter().find(|i| i.name == interface);
    let Some(i) = found else {
        let names: Vec<String> = netdev::get_interfaces().into_iter().map(|i| i.name).collect();
        return Err(LinkError::new(link, format!("no network interface {interface:?} (have: {})", names.join(", "))));
    };
    let addrs: Vec<IpAddr> = i.ipv4.iter().map(|n| IpAddr::V4(n.addr())).collect();
    if addrs.is_empty() {
        return Err(LinkError::new(link, format!("interface {interface:?} has no IPv4 address")));
    }
    Ok(addrs)
}

/// A participant in `domain_id` that uses only `interface`.
pub fn participant(domain_id: u16, interface: &str) -> Result<DomainParticipant, LinkError> {
    let addrs = interface_addrs(interface)?;
    DomainParticipantBuilder::new(domain_id)
        .with_only_networks(addrs)
        .build()
        .map_err(|e| LinkError::new(format!("dds domain {domain_id} on {interface}"), format!("cannot create a participant: {e:?}")))
}

/// Writer QoS: reliable, volatile, keep last `depth`.
pub fn writer_qos(depth: i32) -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(Reliability::Reliable { max_blocking_time: rustdds::Duration::from_millis(100) })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
        .build()
}

/// Reader QoS: best effort, volatile, keep last `depth`.
pub fn reader_qos(depth: i32) -> QosPolicies {
    QosPolicyBuilder::new().reliability(Reliability::BestEffort).durability(Durability::Volatile).history(History::KeepLast { depth }).build()
}

fn dds_err(what: &str, e: impl std::fmt::Debug) -> LinkError {
    LinkError::new(format!("dds {what}"), format!("{e:?}"))
}

/// A writer for `topic` of type `type_name`.
pub fn writer<T: XcdrType>(dp: &DomainParticipant, topic: &str, type_name: &str, depth: i32) -> Result<Writer<T>, LinkError> {
    let qos = writer_qos(depth);
    let t = dp.create_topic(topic.into(), type_name.into(), &qos, TopicKind::NoKey).map_err(|e| dds_err(topic, e))?;
    let p = dp.create_publisher(&qos).map_err(|e| dds_err(topic, e))?;
    p.create_datawriter_no_key::<T, Xcdr<T>>(&t, None).map_err(|e| dds_err(topic, e))
}

/// A reader for `topic` of type `type_name`.
pub fn reader<T: XcdrType>(dp: &DomainParticipant, topic: &str, type_name: &str, depth: i32) -> Result<Reader<T>, LinkError> {
    let qos = reader_qos(depth);
    let t = dp.create_topic(topic.into(), type_name.into(), &qos, TopicKind::NoKey).map_err(|e| dds_err(topic, e))?;
    let s = dp.create_subscriber(&qos).map_err(|e| dds_err(topic, e))?;
    s.create_datareader_no_key::<T, Xcdr<T>>(&t, None).map_err(|e| dds_err(topic, e))
}

/// Takes the next sample of `r` (None when there is none); undecodable samples are errors.
pub fn take<T: XcdrType>(r: &mut Reader<T>, what: &str) -> Result<Option<T>, LinkError> {
    match r.take_next_sample() {
        Ok(Some(s)) => Ok(Some(s.into_value())),
        Ok(None) => Ok(None),
        Err(e) => Err(LinkError::transient(format!("dds {what}"), format!("{e:?}"))),
    }
}

/// The driver's side of the sport service over DDS.
pub struct DdsSportLink {
    // Dropped last: the participant owns the threads behind the endpoints.
    sport_req: Writer<Request>,
    switcher_req: Writer<Request>,
    sport_resp: Reader<Response>,
    switcher_resp: Reader<Response>,
    state: Reader<SportModeState>,
    /// Readers matched by the sport and motion-switcher request writers.
    matched: [i32; 2],
    _dp: DomainParticipant,
}

impl DdsSportLink {
    /// Joins `domain_id` on `interface` and creates the endpoints.
    pub fn open(domain_id: u16, interface: &str) -> Result<Self, LinkError> {
        let dp = participant(domain_id, interface)?;
        Ok(Self {
            sport_req: writer(&dp, TOPIC_SPORT_REQUEST, REQUEST_TYPE, 16)?,
            switcher_req: writer(&dp, TOPIC_MOTION_SWITCHER_REQUEST, REQUEST_TYPE, 4)?,
            sport_resp: reader(&dp, TOPIC_SPORT_RESPONSE, RESPONSE_TYPE, 32)?,
            switcher_resp: reader(&dp, TOPIC_MOTION_SWITCHER_RESPONSE, RESPONSE_TYPE, 8)?,
            state: reader(&dp, TOPIC_SPORT_MODE_STATE, SPORT_MODE_STATE_TYPE, 1)?,
            matched: [0; 2],
            _dp: dp,
        })
    }
}

impl SportLink for DdsSportLink {
    fn send(&mut self, service: Service, request: &Request) -> Result<(), LinkError> {
        let w = match service {
            Service::Sport => &self.sport_req,
            Service::MotionSwitcher => &self.switcher_req,
        };
        w.write(request.clone(), None).map_err(|e| LinkError::transient(format!("dds {service:?} request"), format!("{e:?}")))
    }

    fn recv_response(&mut self) -> Result<Option<(Service, Response)>, LinkError> {
        if let Some(r) = take(&mut self.sport_resp, TOPIC_SPORT_RESPONSE)? {
            return Ok(Some((Service::Sport, r)));
        }
        Ok(take(&mut self.switcher_resp, TOPIC_MOTION_SWITCHER_RESPONSE)?.map(|r| (Service::MotionSwitcher, r)))
    }

    fn request_matched(&mut self, service: Service) -> bool {
        let (w, n) = match service {
            Service::Sport => (&self.sport_req, &mut self.matched[0]),
            Service::MotionSwitcher => (&self.switcher_req, &mut self.matched[1]),
        };
        while let Some(st) = w.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = st {
                *n = current.count();
            }
        }
        *n > 0
    }

    fn recv_state(&mut self) -> Result<Option<SportModeState>, LinkError> {
        let mut newest = None;
        while let Some(s) = take(&mut self.state, TOPIC_SPORT_MODE_STATE)? {
            newest = Some(s);
        }
        Ok(newest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interface_is_looked_up_by_name_and_a_missing_one_is_named() {
        assert!(interface_addrs("lo").unwrap().contains(&IpAddr::V4(std::net::Ipv4Addr::LOCALHOST)));
        let e = interface_addrs("nope0").unwrap_err();
        assert!(e.reason.contains("no network interface \"nope0\" (have: ") && e.reason.contains("lo"), "{e}");
        assert!(participant(1, "nope0").is_err());
    }

    #[test]
    fn the_adapter_carries_the_codec_bytes() {
        let r = Request::new(7, crate::codec::go2::API_MOVE, "{}", true);
        let body = <Xcdr<Request> as SerializerAdapter<Request>>::to_bytes(&r).unwrap();
        assert_eq!(&body[..], &r.encode()[4..]);
        let back: Request = XcdrDecoder.decode_bytes(&body, RepresentationIdentifier::CDR_LE).unwrap();
        assert_eq!(back, r);
    }
}
