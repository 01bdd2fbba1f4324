//! ZeroMQ PUB/SUB over TCP, the subset tennicam needs, in std Rust (ZMTP 3.0, NULL security).
//!
//! The wire protocol is the ZeroMQ Message Transport Protocol 3.0 (ZeroMQ RFC 23,
//! `rfc.zeromq.org/spec/23`): each side sends a 64-byte greeting (signature `0xFF`, 8
//! padding bytes, `0x7F`; version 3.0; mechanism `NULL` padded to 20 bytes; as-server 0;
//! 31 filler bytes), then a `READY` command carrying the property `Socket-Type`, then
//! frames: one flags byte (bit 0 MORE, bit 1 LONG, bit 2 COMMAND), the size (one byte, or
//! 8 bytes big-endian when LONG) and the body. A subscriber subscribes by sending the
//! message `0x01` + prefix (ZMTP 3.0; a 3.1 peer's `SUBSCRIBE` command is accepted too);
//! the publisher sends each message to every peer with a matching prefix.
//!
//! Why our own: the lab's vision host is libzmq's PUB; this subset interoperates with it
//! (`tests/zmtp_interop.rs` runs both directions against libzmq 4.3.4 under the feature
//! `libzmq-interop`), builds in no time, and is blocking with timeouts like the driver's
//! threads. Not implemented: other socket types, security mechanisms, multi-hop
//! forwarding, heartbeats (libzmq sends none unless configured). A subscriber reconnects
//! on its own (every 100 ms) as libzmq's does.

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// A ZMTP failure: the message names the endpoint or the step.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("ZeroMQ (ZMTP): {0}")]
pub struct ZmtpError(pub String);

const FLAG_MORE: u8 = 0x01;
const FLAG_LONG: u8 = 0x02;
const FLAG_COMMAND: u8 = 0x04;
/// Largest frame accepted, bytes (a tennicam frame is under 200).
const MAX_FRAME: u64 = 1 << 20;
/// Messages a subscriber buffers before it drops new ones (libzmq's default HWM).
const RECV_QUEUE: usize = 1000;

/// `tcp://HOST:PORT` -> `HOST:PORT` (`*` as host: all interfaces; as port: any free one).
pub fn tcp_address(endpoint: &str) -> Result<String, ZmtpError> {
    let rest = endpoint.strip_prefix("tcp://").ok_or_else(|| {
        ZmtpError(format!(
            "endpoint `{endpoint}` must be tcp://HOST:PORT (the only transport here)"
        ))
    })?;
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| ZmtpError(format!("endpoint `{endpoint}` has no :PORT")))?;
    let host = if host == "*" { "0.0.0.0" } else { host };
    let port = if port == "*" { "0" } else { port };
    port.parse::<u16>().map_err(|_| {
        ZmtpError(format!(
            "endpoint `{endpoint}`: port `{port}` is not a number"
        ))
    })?;
    if host.is_empty() {
        return Err(ZmtpError(format!("endpoint `{endpoint}` has no host")));
    }
    Ok(format!("{host}:{port}"))
}

/// The 64-byte greeting of ZMTP 3.0 with the NULL mechanism.
pub fn greeting() -> [u8; 64] {
    let mut g = [0u8; 64];
    g[0] = 0xFF;
    g[9] = 0x7F;
    g[10] = 3;
    g[11] = 0;
    g[12..16].copy_from_slice(b"NULL");
    g
}

/// Checks a peer's greeting: signature, version 3 or newer, mechanism NULL.
pub fn check_greeting(g: &[u8; 64]) -> Result<(), ZmtpError> {
    if g[0] != 0xFF || g[9] & 1 != 1 {
        return Err(ZmtpError(
            "peer is not a ZMTP 3 endpoint (bad signature)".into(),
        ));
    }
    if g[10] < 3 {
        return Err(ZmtpError(format!("peer speaks ZMTP {}, not 3", g[10])));
    }
    let mech = &g[12..32];
    let end = mech.iter().position(|&b| b == 0).unwrap_or(20);
    if &mech[..end] != b"NULL" {
        return Err(ZmtpError(format!(
            "peer's security mechanism `{}` is not NULL",
            String::from_utf8_lossy(&mech[..end])
        )));
    }
    Ok(())
}

/// One frame on the wire: flags, size, body.
pub fn encode_frame(flags: u8, body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 9);
    if body.len() > 255 {
        out.push(flags | FLAG_LONG);
        out.extend_from_slice(&(body.len() as u64).to_be_bytes());
    } else {
        out.push(flags & !FLAG_LONG);
        out.push(body.len() as u8);
    }
    out.extend_from_slice(body);
    out
}

/// The `READY` command with `Socket-Type` = `socket_type`.
pub fn ready_command(socket_type: &str) -> Vec<u8> {
    let mut body = vec![5u8];
    body.extend_from_slice(b"READY");
    body.push(11);
    body.extend_from_slice(b"Socket-Type");
    body.extend_from_slice(&(socket_type.len() as u32).to_be_bytes());
    body.extend_from_slice(socket_type.as_bytes());
    encode_frame(FLAG_COMMAND, &body)
}

/// A frame read back: flags and body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawFrame {
    /// Flags byte.
    pub flags: u8,
    /// Body.
    pub body: Vec<u8>,
}

impl RawFrame {
    /// A command frame.
    pub fn is_command(&self) -> bool {
        self.flags & FLAG_COMMAND != 0
    }
    /// More frames of the same message follow.
    pub fn more(&self) -> bool {
        self.flags & FLAG_MORE != 0
    }
    /// The command's name, for a command frame.
    pub fn command_name(&self) -> Option<&[u8]> {
        let n = *self.body.first()? as usize;
        self.body.get(1..1 + n)
    }
}

/// Reads one frame.
pub fn read_frame(r: &mut impl Read) -> std::io::Result<RawFrame> {
    let mut h = [0u8; 1];
    r.read_exact(&mut h)?;
    let flags = h[0];
    let size = if flags & FLAG_LONG != 0 {
        let mut s = [0u8; 8];
        r.read_exact(&mut s)?;
        u64::from_be_bytes(s)
    } else {
        let mut s = [0u8; 1];
        r.read_exact(&mut s)?;
        u64::from(s[0])
    };
    if size > MAX_FRAME {
        return Err(std::io::Error::new(
            ErrorKind::InvalidData,
            format!("frame of {size} bytes is larger than {MAX_FRAME}"),
        ));
    }
    let mut body = vec![0u8; size as usize];
    r.read_exact(&mut body)?;
    Ok(RawFrame { flags, body })
}

/// The value of property `name` in a `READY` command's body.
pub fn ready_property<'a>(body: &'a [u8], name: &str) -> Option<&'a [u8]> {
    let mut i = 1 + *body.first()? as usize;
    while i < body.len() {
        let nl = *body.get(i)? as usize;
        let n = body.get(i + 1..i + 1 + nl)?;
        let vl_bytes = body.get(i + 1 + nl..i + 5 + nl)?;
        let vl = u32::from_be_bytes([vl_bytes[0], vl_bytes[1], vl_bytes[2], vl_bytes[3]]) as usize;
        let v = body.get(i + 5 + nl..i + 5 + nl + vl)?;
        if n.eq_ignore_ascii_case(name.as_bytes()) {
            return Some(v);
        }
        i += 5 + nl + vl;
    }
    None
}

/// Greeting and READY exchange on a fresh connection; checks the peer's socket type.
fn handshake(s: &mut TcpStream, mine: &str, want_peer: &str) -> Result<(), ZmtpError> {
    let io = |what: &'static str| move |e: std::io::Error| ZmtpError(format!("{what}: {e}"));
    s.write_all(&greeting()).map_err(io("send greeting"))?;
    let mut g = [0u8; 64];
    s.read_exact(&mut g).map_err(io("read greeting"))?;
    check_greeting(&g)?;
    s.write_all(&ready_command(mine))
        .map_err(io("send READY"))?;
    let f = read_frame(s).map_err(io("read READY"))?;
    match f.command_name() {
        Some(b"READY") if f.is_command() => {}
        Some(b"ERROR") if f.is_command() => {
            return Err(ZmtpError(format!(
                "peer refused: {}",
                String::from_utf8_lossy(f.body.get(7..).unwrap_or(&[]))
            )));
        }
        _ => return Err(ZmtpError("peer sent no READY command".into())),
    }
    let ty = ready_property(&f.body, "Socket-Type").unwrap_or(b"");
    if !ty.eq_ignore_ascii_case(want_peer.as_bytes()) {
        return Err(ZmtpError(format!(
            "peer is a {} socket, a {want_peer} was expected",
            String::from_utf8_lossy(ty)
        )));
    }
    Ok(())
}

struct Peer {
    stream: TcpStream,
    subscriptions: Arc<Mutex<Vec<Vec<u8>>>>,
    alive: Arc<AtomicBool>,
}

/// A PUB socket bound to a TCP port: every connected SUB peer gets each message whose
/// beginning matches one of its subscriptions. A slow peer (a write blocked for more
/// than 20 ms) is dropped, as libzmq drops messages past its high-water mark.
pub struct Publisher {
    endpoint: String,
    peers: Arc<Mutex<Vec<Peer>>>,
    stop: Arc<AtomicBool>,
    accept: Option<JoinHandle<()>>,
}

impl Publisher {
    /// Binds `endpoint` (`tcp://HOST:PORT`, port `*`: any free one) and accepts peers in a
    /// thread.
    pub fn bind(endpoint: &str) -> Result<Self, ZmtpError> {
        let addr = tcp_address(endpoint)?;
        let listener =
            TcpListener::bind(&addr).map_err(|e| ZmtpError(format!("bind {endpoint}: {e}")))?;
        let local = listener
            .local_addr()
            .map_err(|e| ZmtpError(format!("bound address: {e}")))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| ZmtpError(format!("listener: {e}")))?;
        let peers: Arc<Mutex<Vec<Peer>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (p2, s2) = (Arc::clone(&peers), Arc::clone(&stop));
        let accept = std::thread::Builder::new()
            .name("zmtp-pub-accept".into())
            .spawn(move || accept_loop(listener, p2, s2))
            .map_err(|e| ZmtpError(format!("spawn: {e}")))?;
        Ok(Self {
            endpoint: format!("tcp://{local}"),
            peers,
            stop,
            accept: Some(accept),
        })
    }

    /// The bound endpoint, with the port chosen.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// Peers connected and handshaken.
    pub fn peers(&self) -> usize {
        lock(&self.peers).len()
    }

    /// Sends one single-frame message to every subscribed peer; returns how many got it.
    pub fn send(&self, msg: &[u8]) -> usize {
        let frame = encode_frame(0, msg);
        let mut peers = lock(&self.peers);
        let mut n = 0;
        peers.retain_mut(|p| {
            if !p.alive.load(Ordering::SeqCst) {
                return false;
            }
            let wanted = lock(&p.subscriptions)
                .iter()
                .any(|s| msg.starts_with(s.as_slice()));
            if !wanted {
                return true;
            }
            match p.stream.write_all(&frame) {
                Ok(()) => {
                    n += 1;
                    true
                }
                Err(_) => {
                    p.alive.store(false, Ordering::SeqCst);
                    let _ = p.stream.shutdown(Shutdown::Both);
                    false
                }
            }
        });
        n
    }
}

impl Drop for Publisher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
        for p in lock(&self.peers).iter() {
            p.alive.store(false, Ordering::SeqCst);
            let _ = p.stream.shutdown(Shutdown::Both);
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn accept_loop(listener: TcpListener, peers: Arc<Mutex<Vec<Peer>>>, stop: Arc<AtomicBool>) {
    while !stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let peers = Arc::clone(&peers);
                // The handshake and the subscription reader of each peer in its own thread.
                let _ = std::thread::Builder::new()
                    .name("zmtp-pub-peer".into())
                    .spawn(move || serve_peer(stream, peers));
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

fn serve_peer(mut stream: TcpStream, peers: Arc<Mutex<Vec<Peer>>>) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
    if handshake(&mut stream, "PUB", "SUB").is_err() {
        let _ = stream.shutdown(Shutdown::Both);
        return;
    }
    let _ = stream.set_read_timeout(None);
    let _ = stream.set_write_timeout(Some(Duration::from_millis(20)));
    let Ok(writer) = stream.try_clone() else {
        return;
    };
    let subscriptions: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let alive = Arc::new(AtomicBool::new(true));
    lock(&peers).push(Peer {
        stream: writer,
        subscriptions: Arc::clone(&subscriptions),
        alive: Arc::clone(&alive),
    });
    while alive.load(Ordering::SeqCst) {
        let Ok(f) = read_frame(&mut stream) else {
            break;
        };
        // ZMTP 3.0: a message 0x01/0x00 + prefix; 3.1: SUBSCRIBE/CANCEL commands.
        let (sub, prefix) = if f.is_command() {
            match f.command_name() {
                Some(b"SUBSCRIBE") => (true, f.body[10..].to_vec()),
                Some(b"CANCEL") => (false, f.body[7..].to_vec()),
                _ => continue,
            }
        } else {
            match f.body.first() {
                Some(1) => (true, f.body[1..].to_vec()),
                Some(0) => (false, f.body[1..].to_vec()),
                _ => continue,
            }
        };
        let mut s = lock(&subscriptions);
        if sub {
            s.push(prefix);
        } else if let Some(i) = s.iter().position(|p| *p == prefix) {
            s.remove(i);
        }
    }
    alive.store(false, Ordering::SeqCst);
}

/// A SUB socket connected to a PUB endpoint, subscribed to every message; a thread reads
/// the messages (reconnecting every 100 ms while the publisher is away) into a bounded
/// queue (1000 messages; newer ones are dropped and counted when it is full), each
/// stamped with its arrival time ([`Received`]).
pub struct Subscriber {
    rx: Receiver<Received>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    dropped: Arc<std::sync::atomic::AtomicU64>,
    queued: Arc<AtomicUsize>,
}

/// One message as the subscriber's reader thread took it off the connection.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Received {
    /// The message's body (the frames of a multi-frame message joined).
    pub body: Vec<u8>,
    /// When the reader thread had read its last frame, ns of the Unix epoch
    /// (`SystemTime`): the message's arrival, before any wait in the queue.
    pub arrival_unix_ns: i64,
}

/// Nanoseconds of the Unix epoch now (0 if the clock is before 1970).
pub fn unix_now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

impl Subscriber {
    /// Connects to `endpoint` (`tcp://HOST:PORT`) with the empty subscription (everything).
    pub fn connect(endpoint: &str) -> Result<Self, ZmtpError> {
        let addr = tcp_address(endpoint)?;
        // Resolve once now, so that a wrong host name is an error at once.
        addr.to_socket_addrs()
            .map_err(|e| ZmtpError(format!("endpoint {endpoint}: {e}")))?;
        let (tx, rx) = sync_channel(RECV_QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let queued = Arc::new(AtomicUsize::new(0));
        let (s2, d2, q2) = (Arc::clone(&stop), Arc::clone(&dropped), Arc::clone(&queued));
        let thread = std::thread::Builder::new()
            .name("zmtp-sub".into())
            .spawn(move || sub_loop(&addr, &tx, &s2, &d2, &q2))
            .map_err(|e| ZmtpError(format!("spawn: {e}")))?;
        Ok(Self {
            rx,
            stop,
            thread: Some(thread),
            dropped,
            queued,
        })
    }

    /// The next message, waiting up to `timeout`; `None` at the timeout.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Vec<u8>> {
        self.recv_stamped_timeout(timeout).map(|r| r.body)
    }

    /// The next message if one is waiting (no wait).
    pub fn try_recv(&self) -> Option<Vec<u8>> {
        self.try_recv_stamped().map(|r| r.body)
    }

    /// The next message with its arrival time, waiting up to `timeout`; `None` at the
    /// timeout.
    pub fn recv_stamped_timeout(&self, timeout: Duration) -> Option<Received> {
        match self.rx.recv_timeout(timeout) {
            Ok(m) => {
                self.queued.fetch_sub(1, Ordering::SeqCst);
                Some(m)
            }
            Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => None,
        }
    }

    /// The next message with its arrival time, if one is waiting (no wait).
    pub fn try_recv_stamped(&self) -> Option<Received> {
        let m = self.rx.try_recv().ok()?;
        self.queued.fetch_sub(1, Ordering::SeqCst);
        Some(m)
    }

    /// Messages waiting in the queue (an upper bound while the reader thread is adding one).
    pub fn queued(&self) -> usize {
        self.queued.load(Ordering::SeqCst)
    }

    /// Messages dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::SeqCst)
    }
}

impl Drop for Subscriber {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn sub_loop(
    addr: &str,
    tx: &SyncSender<Received>,
    stop: &AtomicBool,
    dropped: &std::sync::atomic::AtomicU64,
    queued: &AtomicUsize,
) {
    while !stop.load(Ordering::SeqCst) {
        let Some(sa) = addr.to_socket_addrs().ok().and_then(|mut a| a.next()) else {
            std::thread::sleep(Duration::from_millis(100));
            continue;
        };
        let Ok(mut s) = TcpStream::connect_timeout(&sa, Duration::from_millis(200)) else {
            std::thread::sleep(Duration::from_millis(100));
            continue;
        };
        let _ = s.set_nodelay(true);
        let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
        if handshake(&mut s, "SUB", "PUB").is_err()
            || s.write_all(&encode_frame(0, &[1u8])).is_err()
        {
            std::thread::sleep(Duration::from_millis(100));
            continue;
        }
        // Short read timeouts so that the stop flag is seen; a timeout inside a frame
        // would desynchronise the stream, so a frame is read in one go once it begins.
        let _ = s.set_read_timeout(Some(Duration::from_millis(100)));
        let mut parts: Vec<u8> = Vec::new();
        'conn: while !stop.load(Ordering::SeqCst) {
            let mut first = [0u8; 1];
            match s.read(&mut first) {
                Ok(0) => break 'conn,
                Ok(_) => {}
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    continue;
                }
                Err(_) => break 'conn,
            }
            let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
            let mut chained = std::io::Read::chain(&first[..], &mut s);
            let f = match read_frame(&mut chained) {
                Ok(f) => f,
                Err(_) => break 'conn,
            };
            let _ = s.set_read_timeout(Some(Duration::from_millis(100)));
            if f.is_command() {
                continue;
            }
            parts.extend_from_slice(&f.body);
            if f.more() {
                continue;
            }
            let msg = Received {
                body: std::mem::take(&mut parts),
                arrival_unix_ns: unix_now_ns(),
            };
            // Counted before it can be received, so that `queued` never goes below 0.
            queued.fetch_add(1, Ordering::SeqCst);
            match tx.try_send(msg) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    queued.fetch_sub(1, Ordering::SeqCst);
                    dropped.fetch_add(1, Ordering::SeqCst);
                }
                Err(TrySendError::Disconnected(_)) => return,
            }
        }
        let _ = s.shutdown(Shutdown::Both);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn greeting_is_zmtp_3_null() {
        let g = greeting();
        assert_eq!(g.len(), 64);
        assert_eq!((g[0], g[9], g[10], g[11]), (0xFF, 0x7F, 3, 0));
        assert_eq!(&g[12..16], b"NULL");
        assert!(g[16..].iter().all(|&b| b == 0));
        check_greeting(&g).unwrap();
        let mut bad = g;
        bad[12..16].copy_from_slice(b"PLAI");
        assert!(check_greeting(&bad).unwrap_err().0.contains("PLAI"));
        bad = g;
        bad[10] = 2;
        assert!(check_greeting(&bad).is_err());
    }

    #[test]
    fn frames_short_and_long_round_trip() {
        let short = encode_frame(FLAG_MORE, b"abc");
        assert_eq!(short, vec![0x01, 3, b'a', b'b', b'c']);
        let body = vec![7u8; 300];
        let long = encode_frame(0, &body);
        assert_eq!(long[0], FLAG_LONG);
        assert_eq!(&long[1..9], &300u64.to_be_bytes());
        let f = read_frame(&mut &long[..]).unwrap();
        assert_eq!(f.body, body);
        assert!(!f.more() && !f.is_command());
        let f = read_frame(&mut &short[..]).unwrap();
        assert!(f.more());
        // A truncated frame is an error, not a panic.
        assert!(read_frame(&mut &long[..100]).is_err());
    }

    #[test]
    fn ready_carries_the_socket_type() {
        // RFC 23's example layout: 0x04, size, 5 "READY", 11 "Socket-Type", len u32 BE, value.
        let r = ready_command("SUB");
        assert_eq!(r[0], FLAG_COMMAND);
        assert_eq!(r[1] as usize, r.len() - 2);
        let f = read_frame(&mut &r[..]).unwrap();
        assert_eq!(f.command_name(), Some(&b"READY"[..]));
        assert_eq!(ready_property(&f.body, "socket-type"), Some(&b"SUB"[..]));
        assert_eq!(ready_property(&f.body, "Identity"), None);
        assert_eq!(&f.body[18..22], &3u32.to_be_bytes());
    }

    #[test]
    fn endpoints_parse_with_clear_errors() {
        assert_eq!(
            tcp_address("tcp://127.0.0.1:7660").unwrap(),
            "127.0.0.1:7660"
        );
        assert_eq!(tcp_address("tcp://*:*").unwrap(), "0.0.0.0:0");
        assert!(tcp_address("udp://x:1").unwrap_err().0.contains("tcp://"));
        assert!(tcp_address("tcp://host").is_err());
        assert!(
            tcp_address("tcp://host:port")
                .unwrap_err()
                .0
                .contains("port")
        );
    }

    #[test]
    fn our_sub_receives_from_our_pub() {
        let p = Publisher::bind("tcp://127.0.0.1:*").unwrap();
        let s = Subscriber::connect(p.endpoint()).unwrap();
        // Wait for the subscription to arrive, then send.
        let mut got = None;
        for i in 0..200 {
            p.send(format!("m{i}").as_bytes());
            if let Some(m) = s.recv_timeout(Duration::from_millis(20)) {
                got = Some(m);
                break;
            }
        }
        let first = got.expect("a message within 4 s");
        assert!(first.starts_with(b"m"));
        p.send(&vec![b'x'; 1000]);
        let mut last = None;
        while let Some(m) = s.recv_timeout(Duration::from_millis(500)) {
            last = Some(m);
            if last.as_ref().is_some_and(|m| m.len() == 1000) {
                break;
            }
        }
        assert_eq!(
            last.unwrap(),
            vec![b'x'; 1000],
            "long frame delivered whole"
        );
    }
}
