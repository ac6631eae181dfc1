//! MAVLink 2 (common dialect, crate `mavlink`) between a gateway and its UAV's autopilot, as a
//! companion computer talks to PX4 or ArduPilot, and the sim node's stand-in vehicle that
//! behaves as PX4 does where it matters.
//!
//! Frames are read with our own scanner over the crate's primitives (CRC, signature, parse), so
//! that every garbage byte, truncated frame, bad CRC, unknown (other-dialect) message and unsigned
//! or wrongly signed message is counted and logged instead of being skipped silently.
//!
//! Frames: our map frame is ENU (REP-103); MAVLink local frames are NED, relative to the
//! autopilot's local origin (`origin`, in map coordinates): x_ned = y_enu - o_y,
//! y_ned = x_enu - o_x, z_ned = -(z_enu - o_z), yaw_ned = pi/2 - yaw_enu.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use mavlink::dialects::common::{MavFrame, MavMessage, PositionTargetTypemask};
use mavlink::{
    MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig, SigningData,
};

/// PX4's custom mode of OFFBOARD in HEARTBEAT.custom_mode (main mode 6 in bits 16-23).
pub const PX4_OFFBOARD_CUSTOM_MODE: u32 = 6 << 16;
/// PX4's main mode number of OFFBOARD (DO_SET_MODE param2).
pub const PX4_MAIN_MODE_OFFBOARD: f32 = 6.0;
/// ArduPilot Copter's GUIDED mode number (DO_SET_MODE param2, HEARTBEAT.custom_mode).
pub const ARDUCOPTER_MODE_GUIDED: f32 = 4.0;
/// SET_POSITION_TARGET type_mask: position and yaw (velocity, acceleration, yaw rate ignored).
pub const TYPE_MASK_POSITION_YAW: u16 = 2552;
/// SET_POSITION_TARGET type_mask: position, velocity feed-forward and yaw.
pub const TYPE_MASK_POSITION_VELOCITY_YAW: u16 = 2496;
/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT: u8 = 191;

/// The flight stack on the other end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Autopilot {
    Px4,
    ArduPilot,
}

impl std::str::FromStr for Autopilot {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "px4" => Ok(Autopilot::Px4),
            "ardupilot" => Ok(Autopilot::ArduPilot),
            o => Err(format!("unknown autopilot `{o}` (px4, ardupilot)")),
        }
    }
}

/// A map-frame (ENU) point as the autopilot's local NED, relative to `origin` (map frame).
pub fn enu_to_ned(p: [f64; 3], origin: [f64; 3]) -> [f32; 3] {
    [
        (p[1] - origin[1]) as f32,
        (p[0] - origin[0]) as f32,
        (-(p[2] - origin[2])) as f32,
    ]
}

/// A local NED point relative to `origin` as a map-frame (ENU) point.
pub fn ned_to_enu(n: [f32; 3], origin: [f64; 3]) -> [f64; 3] {
    [
        origin[0] + f64::from(n[1]),
        origin[1] + f64::from(n[0]),
        origin[2] - f64::from(n[2]),
    ]
}

/// ENU yaw (from east, counter-clockwise) as NED yaw (from north, clockwise), in (-pi, pi].
pub fn yaw_enu_to_ned(yaw: f64) -> f64 {
    let y = std::f64::consts::FRAC_PI_2 - yaw;
    y.sin().atan2(y.cos())
}

/// A MAVLink 2 signing key from a file: 64 hex digits (the 32-byte secret), or else any
/// passphrase, whose SHA-256 is the secret (as MAVProxy's `signing setup` does).
pub fn read_signing_key(path: &std::path::Path) -> Result<[u8; 32]> {
    use sha2::Digest;
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the MAVLink signing key {}", path.display()))?;
    let t = text.trim();
    if t.is_empty() {
        bail!("the MAVLink signing key file {} is empty", path.display());
    }
    if t.len() == 64 && t.chars().all(|c| c.is_ascii_hexdigit()) {
        let mut k = [0u8; 32];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).expect("hex checked");
        }
        return Ok(k);
    }
    Ok(sha2::Sha256::digest(t.as_bytes()).into())
}

/// What the link refused or could not read, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub frames: u64,
    pub garbage_bytes: u64,
    pub truncated: u64,
    pub bad_crc: u64,
    pub unknown_message: u64,
    pub unsigned: u64,
    pub bad_signature: u64,
    pub undecodable: u64,
    /// udpin: datagrams from a sender other than the locked peer (or, before the lock, good
    /// MAVLink from another system than the expected one), ignored.
    pub foreign: u64,
}

impl LinkCounters {
    /// Everything refused.
    pub fn refused(&self) -> u64 {
        self.truncated
            + self.bad_crc
            + self.unknown_message
            + self.unsigned
            + self.bad_signature
            + self.undecodable
    }
}

/// Splits a byte stream (TCP) or datagrams (UDP) into checked MAVLink 1 and 2 messages.
pub struct FrameScanner {
    buf: Vec<u8>,
    /// Datagrams: a frame cut at the end of a datagram is truncated (UDP); otherwise wait.
    datagrams: bool,
    signing: Option<SigningData>,
    pub counters: LinkCounters,
}

impl FrameScanner {
    /// A scanner; with `signing`, unsigned and wrongly signed messages (and MAVLink 1, which
    /// cannot be signed) are refused.
    pub fn new(datagrams: bool, signing: Option<SigningData>) -> Self {
        FrameScanner {
            buf: Vec::new(),
            datagrams,
            signing,
            counters: LinkCounters::default(),
        }
    }

    /// Feeds bytes; returns the messages they complete.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<(MavHeader, MavMessage)> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        loop {
            let start = self.buf.iter().position(|&b| b == 0xFD || b == 0xFE);
            let Some(start) = start else {
                self.counters.garbage_bytes += self.buf.len() as u64;
                self.buf.clear();
                break;
            };
            if start > 0 {
                self.counters.garbage_bytes += start as u64;
                self.buf.drain(..start);
            }
            match self.frame() {
                Frame::NeedMore => {
                    if self.datagrams {
                        self.counters.truncated += 1;
                        self.buf.clear();
                    }
                    break;
                }
                Frame::Skip(n) => {
                    self.buf.drain(..n);
                }
                Frame::Message(n, h, m) => {
                    self.counters.frames += 1;
                    out.push((h, *m));
                    self.buf.drain(..n);
                }
            }
        }
        if self.datagrams {
            self.counters.garbage_bytes += self.buf.len() as u64;
            self.buf.clear();
        }
        out
    }

    fn frame(&mut self) -> Frame {
        let b = &self.buf;
        let v2 = b[0] == 0xFD;
        let header = if v2 { 10 } else { 6 };
        if b.len() < header {
            return Frame::NeedMore;
        }
        let len = b[1] as usize;
        let signed = v2 && b[2] & 0x01 != 0;
        let total = header + len + 2 + if signed { 13 } else { 0 };
        if b.len() < total {
            return Frame::NeedMore;
        }
        let (msgid, seq, sys, comp) = if v2 {
            (
                u32::from(b[7]) | u32::from(b[8]) << 8 | u32::from(b[9]) << 16,
                b[4],
                b[5],
                b[6],
            )
        } else {
            (u32::from(b[5]), b[2], b[3], b[4])
        };
        if MavMessage::default_message_from_id(msgid).is_none() {
            self.counters.unknown_message += 1;
            tracing::debug!(msgid, "MAVLink message outside the common dialect");
            return Frame::Skip(total);
        }
        let crc = mavlink::calculate_crc(&b[1..header + len], MavMessage::extra_crc(msgid));
        let got = u16::from_le_bytes([b[header + len], b[header + len + 1]]);
        if crc != got {
            self.counters.bad_crc += 1;
            // Resynchronise on the next start byte.
            return Frame::Skip(1);
        }
        if let Some(sd) = &self.signing {
            if !v2 || !signed {
                self.counters.unsigned += 1;
                return Frame::Skip(total);
            }
            let mut raw = MAVLinkV2MessageRaw::new();
            raw.as_mut_slice()[..total].copy_from_slice(&b[..total]);
            if !sd.verify_signature(&raw) {
                self.counters.bad_signature += 1;
                return Frame::Skip(total);
            }
        }
        let version = if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        };
        match MavMessage::parse(version, msgid, &b[header..header + len]) {
            Ok(m) => Frame::Message(
                total,
                MavHeader {
                    system_id: u32::from(sys),
                    component_id: comp,
                    sequence: seq,
                },
                Box::new(m),
            ),
            Err(e) => {
                self.counters.undecodable += 1;
                tracing::debug!(msgid, error = %e, "undecodable MAVLink payload");
                Frame::Skip(total)
            }
        }
    }
}

enum Frame {
    NeedMore,
    Skip(usize),
    Message(usize, MavHeader, Box<MavMessage>),
}

/// A MAVLink transport, as the mavlink crate's URLs name them: `udpin:HOST:PORT` (listen;
/// the peer is locked to the first sender of valid MAVLink from the expected system, see
/// [`Endpoint::poll`]), `udpout:HOST:PORT`, `tcpout:HOST:PORT`.
pub enum Transport {
    UdpIn {
        sock: UdpSocket,
        /// The locked peer: replies go there, datagrams from anyone else are ignored.
        peer: Option<SocketAddr>,
        /// The sender of the datagram `recv` read last.
        last_from: Option<SocketAddr>,
    },
    UdpOut {
        sock: UdpSocket,
    },
    TcpOut {
        stream: TcpStream,
    },
}

impl Transport {
    /// Opens the transport of `url`; reads time out after `poll`.
    pub fn open(url: &str, poll: Duration) -> Result<Transport> {
        let (kind, addr) = url.split_once(':').with_context(|| {
            format!("MAVLink URL `{url}`: expected udpin:HOST:PORT, udpout:HOST:PORT or tcpout:HOST:PORT")
        })?;
        let resolve = || -> Result<SocketAddr> {
            addr.to_socket_addrs()
                .with_context(|| format!("MAVLink URL `{url}`: `{addr}` is no HOST:PORT"))?
                .next()
                .with_context(|| format!("MAVLink URL `{url}`: `{addr}` resolves to nothing"))
        };
        let t = match kind {
            "udpin" => {
                let sock = UdpSocket::bind(resolve()?)
                    .with_context(|| format!("binding the MAVLink socket {addr}"))?;
                sock.set_read_timeout(Some(poll))?;
                Transport::UdpIn {
                    sock,
                    peer: None,
                    last_from: None,
                }
            }
            "udpout" => {
                let sock = UdpSocket::bind("0.0.0.0:0")?;
                sock.connect(resolve()?)
                    .with_context(|| format!("MAVLink udpout to {addr}"))?;
                sock.set_read_timeout(Some(poll))?;
                Transport::UdpOut { sock }
            }
            "tcpout" => {
                let stream = TcpStream::connect_timeout(&resolve()?, Duration::from_secs(5))
                    .with_context(|| format!("MAVLink tcpout: connecting to {addr}"))?;
                stream.set_read_timeout(Some(poll))?;
                stream.set_nodelay(true)?;
                Transport::TcpOut { stream }
            }
            other => {
                bail!("MAVLink URL `{url}`: unknown transport `{other}` (udpin, udpout, tcpout)")
            }
        };
        Ok(t)
    }

    /// Whether reads come as datagrams.
    pub fn datagrams(&self) -> bool {
        !matches!(self, Transport::TcpOut { .. })
    }

    /// Reads what arrived (empty after the poll timeout).
    pub fn recv(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let r = match self {
            Transport::UdpIn {
                sock, last_from, ..
            } => sock.recv_from(buf).map(|(n, from)| {
                *last_from = Some(from);
                n
            }),
            Transport::UdpOut { sock } => sock.recv(buf),
            Transport::TcpOut { stream } => match stream.read(buf) {
                Ok(0) => Err(io::Error::new(
                    io::ErrorKind::ConnectionAborted,
                    "the autopilot closed the TCP link",
                )),
                r => r,
            },
        };
        match r {
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                Ok(0)
            }
            // A udpout peer that is not up yet answers ICMP port unreachable: not an error.
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused && self.datagrams() => Ok(0),
            r => r,
        }
    }

    /// Sends one frame (dropped while a udpin transport has heard no peer yet).
    pub fn send(&mut self, frame: &[u8]) -> io::Result<()> {
        match self {
            Transport::UdpIn { sock, peer, .. } => match peer {
                Some(p) => sock.send_to(frame, *p).map(|_| ()),
                None => Ok(()),
            },
            Transport::UdpOut { sock } => match sock.send(frame) {
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
                r => r.map(|_| ()),
            },
            Transport::TcpOut { stream } => stream.write_all(frame),
        }
    }
}

/// One end of a link: a transport, a frame scanner, our ids and the signing state.
pub struct Endpoint {
    /// udpin: the system whose first valid message locks the peer (`None`: any system).
    pub expect_system: Option<u8>,
    pub transport: Transport,
    pub scanner: FrameScanner,
    signing: Option<SigningData>,
    pub system_id: u8,
    pub component_id: u8,
    seq: u8,
    buf: Vec<u8>,
    last_report: std::time::Instant,
    reported: LinkCounters,
    name: String,
}

impl Endpoint {
    /// Opens `url` as system/component `system_id`/`component_id`; with `key`, outgoing
    /// messages are signed (link id `link_id`) and incoming ones must be.
    pub fn open(
        name: &str,
        url: &str,
        system_id: u8,
        component_id: u8,
        key: Option<[u8; 32]>,
        link_id: u8,
    ) -> Result<Endpoint> {
        if system_id == 0 {
            bail!("MAVLink system id 0 is the broadcast id; use 1..=255");
        }
        let transport = Transport::open(url, Duration::from_millis(2))?;
        let signing =
            |k: [u8; 32]| SigningData::from_config(SigningConfig::new(k, link_id, true, false));
        Ok(Endpoint {
            expect_system: None,
            scanner: FrameScanner::new(transport.datagrams(), key.map(signing)),
            transport,
            signing: key.map(signing),
            system_id,
            component_id,
            seq: 0,
            buf: vec![0u8; 4096],
            last_report: std::time::Instant::now(),
            reported: LinkCounters::default(),
            name: name.to_string(),
        })
    }

    /// Sends a message as MAVLink 2 (signed when signing is on).
    pub fn send(&mut self, msg: &MavMessage) -> Result<()> {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut frame = Vec::with_capacity(300);
        mavlink::write_v2_msg_signed(&mut frame, header, msg, self.signing.as_ref())
            .map_err(|e| anyhow::anyhow!("encoding {}: {e:?}", msg.message_name()))?;
        self.transport
            .send(&frame)
            .with_context(|| format!("{}: sending {}", self.name, msg.message_name()))
    }

    /// The udpin peer, once locked.
    pub fn peer(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::UdpIn { peer, .. } => *peer,
            _ => None,
        }
    }

    /// Forgets the udpin peer (after a link loss): the next sender of valid MAVLink from the
    /// expected system becomes the peer.
    pub fn unlock(&mut self) {
        if let Transport::UdpIn { peer, .. } = &mut self.transport {
            if let Some(p) = peer.take() {
                tracing::warn!(link = %self.name, peer = %p, "MAVLink peer unlocked");
            }
        }
    }

    /// Reads what arrived within the poll time; logs refused input at most once a second.
    ///
    /// udpin: the first sender of a valid message from the expected system (`expect_system`,
    /// any system if `None`) becomes the peer; from then on datagrams from anyone else are
    /// ignored and counted as `foreign`, and before that only the expected system's messages
    /// are taken (a stray sender cannot become the peer with garbage or another system's
    /// traffic).
    pub fn poll(&mut self) -> Result<Vec<(MavHeader, MavMessage)>> {
        let n = self
            .transport
            .recv(&mut self.buf)
            .with_context(|| format!("{}: reading", self.name))?;
        let out = if n > 0 {
            let bytes = self.buf[..n].to_vec();
            match &mut self.transport {
                Transport::UdpIn {
                    peer, last_from, ..
                } => {
                    let from = *last_from;
                    if peer.is_some() && *peer != from {
                        self.scanner.counters.foreign += 1;
                        Vec::new()
                    } else {
                        let msgs = self.scanner.push(&bytes);
                        let expected = |h: &MavHeader| {
                            self.expect_system
                                .is_none_or(|s| h.system_id == u32::from(s))
                        };
                        if peer.is_none() {
                            let (ours, theirs): (Vec<_>, Vec<_>) =
                                msgs.into_iter().partition(|(h, _)| expected(h));
                            self.scanner.counters.foreign += theirs.len() as u64;
                            if !ours.is_empty() {
                                *peer = from;
                                tracing::info!(
                                    link = %self.name,
                                    peer = ?from,
                                    system_id = ours[0].0.system_id,
                                    "MAVLink peer locked"
                                );
                            }
                            ours
                        } else {
                            msgs
                        }
                    }
                }
                _ => self.scanner.push(&bytes),
            }
        } else {
            Vec::new()
        };
        let c = self.scanner.counters;
        if (c.refused() != self.reported.refused()
            || c.garbage_bytes != self.reported.garbage_bytes
            || c.foreign != self.reported.foreign)
            && self.last_report.elapsed() >= Duration::from_secs(1)
        {
            tracing::warn!(
                link = %self.name,
                garbage_bytes = c.garbage_bytes,
                truncated = c.truncated,
                bad_crc = c.bad_crc,
                unknown_message = c.unknown_message,
                unsigned = c.unsigned,
                bad_signature = c.bad_signature,
                undecodable = c.undecodable,
                foreign = c.foreign,
                "MAVLink input refused (totals so far)"
            );
            self.reported = c;
            self.last_report = std::time::Instant::now();
        }
        Ok(out)
    }

    /// Logs the final counters.
    pub fn log_totals(&self) {
        let c = self.scanner.counters;
        tracing::info!(
            link = %self.name,
            frames = c.frames,
            garbage_bytes = c.garbage_bytes,
            truncated = c.truncated,
            bad_crc = c.bad_crc,
            unknown_message = c.unknown_message,
            unsigned = c.unsigned,
            bad_signature = c.bad_signature,
            undecodable = c.undecodable,
            foreign = c.foreign,
            "MAVLink link totals"
        );
    }
}

/// SET_POSITION_TARGET_LOCAL_NED for a map-frame setpoint (position with yaw, explicit frame
/// MAV_FRAME_LOCAL_NED and type_mask 2552; with `velocity`, also the feed-forward velocity).
pub fn position_target(
    setpoint_enu: [f64; 3],
    yaw_enu: f64,
    velocity_enu: Option<[f64; 3]>,
    origin: [f64; 3],
    time_boot_ms: u32,
    target: (u8, u8),
) -> MavMessage {
    let p = enu_to_ned(setpoint_enu, origin);
    let v = velocity_enu.map(|v| enu_to_ned(v, [0.0; 3]));
    let mask = if v.is_some() {
        TYPE_MASK_POSITION_VELOCITY_YAW
    } else {
        TYPE_MASK_POSITION_YAW
    };
    let v = v.unwrap_or([0.0; 3]);
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        mavlink::dialects::common::SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms,
            x: p[0],
            y: p[1],
            z: p[2],
            vx: v[0],
            vy: v[1],
            vz: v[2],
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: yaw_enu_to_ned(yaw_enu) as f32,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_truncate(mask),
            target_system: target.0,
            target_component: target.1,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enu_and_ned_swap_x_y_and_flip_z() {
        let o = [100.0, 200.0, 0.0];
        // 10 m east, 20 m north, 150 m up of the origin: NED (20, 10, -150).
        assert_eq!(enu_to_ned([110.0, 220.0, 150.0], o), [20.0, 10.0, -150.0]);
        assert_eq!(ned_to_enu([20.0, 10.0, -150.0], o), [110.0, 220.0, 150.0]);
        // Facing east (ENU yaw 0) is NED yaw 90 deg; facing north (ENU 90 deg) is NED 0.
        assert!((yaw_enu_to_ned(0.0) - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!(yaw_enu_to_ned(std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((yaw_enu_to_ned(std::f64::consts::PI) + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn the_type_masks_are_the_documented_bits() {
        // Ignore vx vy vz (8, 16, 32), afx afy afz (64, 128, 256) and yaw rate (2048).
        assert_eq!(TYPE_MASK_POSITION_YAW, 8 + 16 + 32 + 64 + 128 + 256 + 2048);
        assert_eq!(TYPE_MASK_POSITION_VELOCITY_YAW, 64 + 128 + 256 + 2048);
        match position_target([1.0, 2.0, 150.0], 0.0, None, [0.0; 3], 500, (1, 1)) {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => {
                assert_eq!(d.type_mask.bits(), 2552);
                assert_eq!(d.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
                assert_eq!((d.x, d.y, d.z), (2.0, 1.0, -150.0));
            }
            _ => unreachable!(),
        }
    }

    fn frame_of(msg: &MavMessage, key: Option<[u8; 32]>) -> Vec<u8> {
        let sd = key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
        let mut v = Vec::new();
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        mavlink::write_v2_msg_signed(&mut v, h, msg, sd.as_ref()).unwrap();
        v
    }

    #[test]
    fn a_udpin_link_locks_its_peer_to_the_first_sender_of_the_expected_system() {
        let mut ep = Endpoint::open("test", "udpin:127.0.0.1:0", 7, 191, None, 0).unwrap();
        ep.expect_system = Some(1);
        let Transport::UdpIn { sock, .. } = &ep.transport else {
            unreachable!("udpin")
        };
        let port = sock.local_addr().unwrap().port();
        let to = format!("127.0.0.1:{port}");
        let sender = || UdpSocket::bind("127.0.0.1:0").unwrap();
        let (noise, other_system, vehicle, spoof) = (sender(), sender(), sender(), sender());
        let hb = MavMessage::HEARTBEAT(mavlink::dialects::common::HEARTBEAT_DATA::default());
        let from_system = |s: u32| {
            let mut v = Vec::new();
            let h = MavHeader {
                system_id: s,
                component_id: 1,
                sequence: 0,
            };
            mavlink::write_v2_msg(&mut v, h, &hb).unwrap();
            v
        };
        // Reads until 25 polls in a row (50 ms) find nothing.
        let drain = |ep: &mut Endpoint| {
            let (mut got, mut idle) = (Vec::new(), 0);
            while idle < 25 {
                let before = ep.scanner.counters;
                let msgs = ep.poll().unwrap();
                let quiet = msgs.is_empty() && ep.scanner.counters == before;
                idle = if quiet { idle + 1 } else { 0 };
                got.extend(msgs);
            }
            got
        };
        // 100 random datagrams and valid MAVLink of system 9: no peer, nothing taken.
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..100 {
            let bytes: Vec<u8> = (0..40)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            noise.send_to(&bytes, &to).unwrap();
        }
        other_system.send_to(&from_system(9), &to).unwrap();
        assert!(drain(&mut ep).is_empty());
        assert_eq!(ep.peer(), None);
        assert_eq!(ep.scanner.counters.foreign, 1);
        assert!(ep.scanner.counters.garbage_bytes > 0);
        // The vehicle (system 1) speaks: it is the peer, and replies go to it.
        vehicle.send_to(&from_system(1), &to).unwrap();
        let got = drain(&mut ep);
        assert_eq!(got.len(), 1);
        assert_eq!(ep.peer(), Some(vehicle.local_addr().unwrap()));
        // Another sender of system 1's messages is ignored from now on.
        spoof.send_to(&from_system(1), &to).unwrap();
        assert!(drain(&mut ep).is_empty());
        assert_eq!(ep.scanner.counters.foreign, 2);
        ep.send(&hb).unwrap();
        vehicle
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut buf = [0u8; 300];
        assert!(
            vehicle.recv(&mut buf).unwrap() > 0,
            "the reply goes to the peer"
        );
        // After a link loss the next valid sender becomes the peer.
        ep.unlock();
        spoof.send_to(&from_system(1), &to).unwrap();
        assert_eq!(drain(&mut ep).len(), 1);
        assert_eq!(ep.peer(), Some(spoof.local_addr().unwrap()));
    }

    #[test]
    fn the_scanner_counts_what_it_refuses() {
        let msg = position_target([1.0, 2.0, 150.0], 0.3, None, [0.0; 3], 500, (1, 1));
        let good = frame_of(&msg, None);
        let mut s = FrameScanner::new(true, None);
        // Garbage around a good frame.
        let mut d = vec![1u8, 2, 3];
        d.extend_from_slice(&good);
        d.extend_from_slice(&[9, 9]);
        assert_eq!(s.push(&d).len(), 1);
        assert_eq!(s.counters.garbage_bytes, 5);
        // A truncated datagram.
        assert!(s.push(&good[..good.len() - 3]).is_empty());
        assert_eq!(s.counters.truncated, 1);
        // A flipped payload byte fails the CRC.
        let mut bad = good.clone();
        bad[12] ^= 0xFF;
        assert!(s.push(&bad).is_empty());
        assert_eq!(s.counters.bad_crc, 1);
        // A message id outside the common dialect.
        let mut other = good.clone();
        other[7] = 0xFF;
        other[8] = 0xFF;
        other[9] = 0x00;
        assert!(s.push(&other).is_empty());
        assert_eq!(s.counters.unknown_message, 1);
        // Signing on: unsigned and wrongly signed are refused, the right key passes.
        let key = [7u8; 32];
        let sd = SigningData::from_config(SigningConfig::new(key, 0, true, false));
        let mut s = FrameScanner::new(true, Some(sd));
        assert!(s.push(&good).is_empty());
        assert_eq!(s.counters.unsigned, 1);
        assert!(s.push(&frame_of(&msg, Some([8u8; 32]))).is_empty());
        assert_eq!(s.counters.bad_signature, 1);
        let ok = s.push(&frame_of(&msg, Some(key)));
        assert_eq!(ok.len(), 1);
        assert_eq!(ok[0].1, msg);
        // MAVLink 1 is accepted on receive (when signing is off).
        let hb = MavMessage::HEARTBEAT(mavlink::dialects::common::HEARTBEAT_DATA::default());
        let mut v1 = Vec::new();
        let h = MavHeader {
            system_id: 3,
            component_id: 1,
            sequence: 9,
        };
        mavlink::write_v1_msg(&mut v1, h, &hb).unwrap();
        assert_eq!(v1[0], 0xFE);
        let got = FrameScanner::new(true, None).push(&v1);
        assert_eq!(got, vec![(h, hb)]);
        // A stream split anywhere reassembles.
        let mut s = FrameScanner::new(false, None);
        let mut got = s.push(&good[..5]);
        got.extend(s.push(&good[5..]));
        assert_eq!(got.len(), 1);
    }

    #[test]
    fn signing_keys_are_hex_or_a_passphrase() {
        let dir = std::env::temp_dir().join(format!("glo-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let hex = dir.join("hex");
        std::fs::write(&hex, "00".repeat(31) + "ff\n").unwrap();
        let mut k = [0u8; 32];
        k[31] = 0xff;
        assert_eq!(read_signing_key(&hex).unwrap(), k);
        let pass = dir.join("pass");
        std::fs::write(&pass, "glo").unwrap();
        use sha2::Digest;
        let want: [u8; 32] = sha2::Sha256::digest(b"glo").into();
        assert_eq!(read_signing_key(&pass).unwrap(), want);
        std::fs::write(&pass, "  \n").unwrap();
        assert!(read_signing_key(&pass).is_err());
    }
}
